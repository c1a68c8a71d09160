"""The paper's experiments, each a description of which runs make which table or figure.

:mod:`~msdpn_bench.experiments.core` runs them (plan, train or reuse, evaluate, profile);
``compare`` makes Table III, ``ablation`` Tables I and II, ``sweep`` the dropout study.
"""
