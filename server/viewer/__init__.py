"""The 3D gait viewer: a viser server that plays stored and interpolated gaits.

The parts, each importable without a browser except the last two:

* ``playback.py``: the :class:`~.playback.Clip` (one period of a gait, copied out of the
  library) and the frame math (``frame_at`` over several strides, ``advance_time``).
* ``kinematics.py``: contact points and force arrows in viser's world (x forward, y
  lateral, z up), from the robot's public API (``generator.robot.default_robot()``, the
  one way the server gets the robot).
* ``terrain.py``: the boxes drawn under a clip, and an interpolated gait's terrain.
* ``sessions.py``: one browser tab (scene, GUI, playback thread, pickers).
* ``viser_app.py``: :class:`~.viser_app.Viewer`, the viser server and the per-tab
  sessions (``start``/``stop``); ``server/app.py`` runs it in the lifespan.

Hot reload: the viewer never keeps a library; every lookup calls ``get_library()``.
``tests/test_viewer.py`` tests the math and a real server with a fake browser client.
"""
