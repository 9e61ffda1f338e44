"""Inventories of rockfall events and magnitude-frequency fits.

``models``; ``parsing`` (reading an upload's file), ``preview`` (validating every row, writing
nothing), ``accepting`` (storing a preview); ``mf_fit`` (the power law, pure) and ``fitting``
(fits of accepted inventories, accepting a fit as a new magnitude-frequency table).
"""
