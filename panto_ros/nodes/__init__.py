"""Node programs of panto_ros: thin adapters (parameters in, topics out, core inside).

Each module has one ``main(args=None)`` registered as a console script and runs on the
backend-neutral interface of :mod:`panto_ros.middleware` (rclpy when available, Cyclone DDS
otherwise).  Importing this package imports no node module and no middleware.
"""
