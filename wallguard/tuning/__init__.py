"""``wallguard tune``: the impedance parameters for the situations, found by Optuna on a suite.

* ``space``: what a trial may choose and the valid model it makes;
* ``study``: the seeded ask/tell driver over a journal file (resumable), trial scoring;
* ``results``: the Pareto front, the chosen set (its knee) and its parameter file.
"""
