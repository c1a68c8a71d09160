"""The paper's experiments: one module per table or figure, each registered in
:mod:`~msdpn_bench.experiments.registry` with the runs it needs, the files it writes and the
claims it checks; :mod:`~msdpn_bench.experiments.core` trains, reuses and evaluates the runs, and
:mod:`~msdpn_bench.experiments.reproduce` runs every experiment of a dataset's protocol.
"""
