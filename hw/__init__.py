"""Hardware adapter: the same policy drives the real ATV over its device protocols.

``protocols`` (pure codecs: SICK CoLa A/B, MicroStrain MIP, NMEA, the drives'
analog command), ``drivers`` (TCP/serial/DAQ device clients publishing typed
samples), ``observation`` (those samples in the env's types, for the env's own
observation builder), ``safety`` (freshness, conditioning, latched states,
heartbeat), ``adapter`` (the fixed-rate loop),
``recorder`` (raw logs and replay) and ``emulators`` (the protocols on loopback
sockets and ptys, driven by the simulator). See PROTOCOLS.md §7. Importing this
package has no side effects; only ``hw.emulators`` imports the simulator.
"""
