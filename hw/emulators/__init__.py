"""Protocol emulators on loopback sockets and ptys, driven by the simulator as the plant.

The only part of ``hw`` that imports the simulator (``carnav_env.world`` and pymunk).
"""
