"""Device drivers: one reader thread per device, latest-value slots, actuator backends."""
