"""Talking to vehicles: the mission protocol (pymavlink or MAVSDK), read-back and comparison.

Takes mission items, never paths or maps.
"""
