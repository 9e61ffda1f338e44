"""Simulator tests: pure library, no Django settings or database needed."""

import os
import sys

sys.path.insert(0, os.path.dirname(__file__))  # sim_scenes, sim_reference
