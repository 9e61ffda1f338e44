"""Calibration of simulator parameters against a measured deposit (thesis 4.3): the runs and
their evaluations (``models``) and the services that plan, evaluate and apply them
(``services``; the search itself is ``simulator.calibration``)."""
