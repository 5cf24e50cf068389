"""Vehicles to test against: the bundled MAVLink emulator and launchers for real SITL binaries."""

from sitl.emulator import DIALECTS, VEHICLES, Faults, VehicleEmulator

__all__ = ["DIALECTS", "VEHICLES", "Faults", "VehicleEmulator"]
