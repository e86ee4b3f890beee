"""Pure, I/O-free device codecs: ``sopas`` (SICK CoLa A/B), ``mip`` (MicroStrain), ``nmea``."""
