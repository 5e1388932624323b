"""Code shared by the test modules (and the benchmarks), imported as ``helpers.<module>``: pyproject's pytest
``pythonpath`` puts tests/ on sys.path, so no test module imports another.

scenes          a minimal scene.yaml for demo folders built by a test
ingest_files    small MVNX / Motive CSV files and demo folders with a known truth
corpus          the bad-input corpus, cut from the committed sample demo
contacts        contact sequences with a known answer (a made-up climb, the sample's C0..C8)
handmade        hand-made plans in the transitions stage's format (and a demo folder ready for validate)
transitions_checks  the transitions stage's checks redone independently on a trajectory
synth_truth     a synthetic demo folder checked against its truth/ files
offscreen       needs_gl: skip a rendering test without offscreen OpenGL
bvh_from_mvnx   a BVH file of an MVNX take (the same segments and motion)
"""
