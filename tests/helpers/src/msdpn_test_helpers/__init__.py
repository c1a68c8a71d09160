"""The helpers of this repository's own tests and benchmarks, in every package; not published.

``msdpn-test-helpers`` is installed (editable) by ``requirements-dev.txt`` only, so that every
package's tests and benchmarks import it under pytest's ``--import-mode=importlib``, and so do
the processes they start (``python -c`` scripts, the ROS client, spawned workers). What a
plugin author's or a user's own test suite may use ships with the packages instead
(docs/plugins.md): :mod:`msdpn_data.testing` (a tiny store, tiny bags),
:mod:`msdpn_bench.testing` (an untrained checkpoint) and :mod:`msdpn_models.testing` (the model
conformance kit).

- :mod:`~msdpn_test_helpers.real`: where the shared real recordings are (beside the
  repository's ``.git``, or ``$MSDPN_SHARED_DATA``);
- :mod:`~msdpn_test_helpers.kitti_nclt`: KITTI and NCLT sources in their exact on-disk formats;
- :mod:`~msdpn_test_helpers.sweeps`: HDL-64E sweeps that behave like real ones, and the real
  KITTI frames of the shared data folder laid out as the converter expects;
- :mod:`~msdpn_test_helpers.kitti_dc`: KITTI depth completion's layouts, written from those
  real frames;
- :mod:`~msdpn_test_helpers.resume`: the SIGKILL-and-resume check of every converter;
- :mod:`~msdpn_test_helpers.compare`: stores compared file by file, or array by array;
- :mod:`~msdpn_test_helpers.disk`: a folder whose disk fills up (the ``small_disk`` fixture);
- :mod:`~msdpn_test_helpers.heap`: what glibc's malloc holds;
- :mod:`~msdpn_test_helpers.modules`: our modules and what each imports (read with ``ast``);
- :mod:`~msdpn_test_helpers.ros`: a real roscore, the node and a bag-playing client as
  processes, and recordings with bad messages.
"""
