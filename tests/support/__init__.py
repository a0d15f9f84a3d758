"""Test machinery that is not part of the product: a one-machine scale-out stack
(:mod:`support.cluster`) and fault injection (:mod:`support.faults`).

Tests import it as ``support`` (pytest puts ``tests/`` on ``sys.path``); a command line needs
``PYTHONPATH=tests`` (README "Everything on one machine").
"""
