"""The paper's experiments: one module per table or figure, each registered in
:mod:`~msdpn_bench.experiments.registry` with the runs it needs, the files it writes and the
claims it checks, as a :mod:`~msdpn_bench.experiments.plan` of runs and evaluations, which
:mod:`~msdpn_bench.experiments.runner` trains, reuses, profiles and evaluates;
:mod:`~msdpn_bench.experiments.reproduce` runs every experiment of a dataset's protocol.
"""
