"""road_id: identify the road profile under a moving vehicle from its body vibration.

Stages, in the order data flows: ``io`` (drive and profile files, bags), ``model`` (the car,
the road, simulation), ``signals`` (measurements on one grid), ``identification`` (the identifier
registry), ``roughness`` (IRI, ISO class), ``evaluation`` (scoring against a truth), ``report``,
``calibration`` and ``fleet``. The core is plain numpy/scipy and never imports rclpy;
``road_id.nodes`` holds the thin ROS 2 wrappers and ``road_id.cli`` the ``road-id`` command line.

Units are SI throughout; frames follow REP 103 (x forward, y left, z up).
"""

__version__ = "0.1.0"
