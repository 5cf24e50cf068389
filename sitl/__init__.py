"""Vehicles to test against: the bundled MAVLink emulator and launchers for real SITL binaries."""

from sitl.emulator import DIALECTS, Faults, VehicleEmulator

__all__ = ["DIALECTS", "Faults", "VehicleEmulator"]
