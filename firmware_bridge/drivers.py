"""What one robot can be asked, in the protocol chosen: binary (default) or ASCII, e-puck1 or e-puck2.

Binary e-puck1: 0xBC speed, 0xB2 proximity, 0xAF steps, 0xB4 LED (epuck.md §1.3).
Binary e-puck2: sercom v2, 0xF7 actuators and 0xF8 all sensors (§2.2). Every 0xF7 packet sets
every LED (Asercom2.c case 0x9), so the driver keeps the LED state and sends it with each wheel
command; an LED change is a 0xF7 packet with the current speeds.
ASCII (both models, §1.2 and §2.1): D, N, Q, L, S, K, each reply line read with read_until(b"\\r\\n").
"""
from __future__ import annotations

import numpy as np

from . import protocol as p
from .link import Epuck1Link

PROTOCOLS = ("binary", "ascii")
MODELS = ("e-puck1", "e-puck2")
CALIBRATION_TIMEOUT_S = 10.0     # K answers its second line when the firmware's calibration is done


class Driver:
    def __init__(self, link: Epuck1Link, model: str = "e-puck1", protocol: str = "binary"):
        if model not in MODELS:
            raise ValueError(f"model must be one of {', '.join(MODELS)}, got {model!r}")
        if protocol not in PROTOCOLS:
            raise ValueError(f"protocol must be one of {', '.join(PROTOCOLS)}, got {protocol!r}")
        self.link, self.model, self.protocol = link, model, protocol
        self.leds = p.Epuck2Leds()
        self._speeds = (0, 0)
        link.expected_model = model           # checked again at every reconnection's handshake
        link.check_model(link.firmware)

    @property
    def firmware(self) -> str:
        return self.link.firmware

    def proximity(self) -> np.ndarray:
        if self.protocol == "ascii":
            return self.link.ascii(p.ascii_request("N"), p.parse_ascii_proximity)
        if self.model == "e-puck2":
            return p.parse_sensors_proximity(self.link.exchange(p.sensors_request(), p.SENSORS_SIZE))
        return p.parse_proximity(self.link.exchange(p.proximity_request(), 16))

    def set_speed(self, left: int, right: int) -> None:
        if self.protocol == "ascii":
            self.link.ascii(p.ascii_request("D", left, right), lambda line: p.parse_ascii_ack(line, "D"))
        elif self.model == "e-puck2":
            self.link.exchange(p.actuators_request(left, right, self.leds.bits, self.leds.rgb), 0)
        else:
            self.link.exchange(p.speed_request(left, right), 0)
        self._speeds = (left, right)

    def steps(self) -> tuple[int, int]:
        if self.protocol == "ascii":
            return self.link.ascii(p.ascii_request("Q"), p.parse_ascii_steps)
        if self.model == "e-puck2":
            return p.parse_sensors_steps(self.link.exchange(p.sensors_request(), p.SENSORS_SIZE))
        return p.parse_steps(self.link.exchange(p.steps_request(), 4))

    def tof_mm(self) -> int:
        """e-puck2's front time-of-flight distance (mm), from the 0xF8 packet."""
        return self.proximity_and_tof()[1]

    def proximity_and_tof(self) -> tuple[np.ndarray, int]:
        """Both from one 0xF8 packet (e-puck2, binary)."""
        if self.model != "e-puck2" or self.protocol != "binary":
            raise ValueError("the time-of-flight sensor is read from e-puck2's binary 0xF8 packet only")
        reply = self.link.exchange(p.sensors_request(), p.SENSORS_SIZE)
        return p.parse_sensors_proximity(reply), p.parse_sensors_tof(reply)

    def set_led(self, led: int, state: int) -> None:
        if self.protocol == "ascii":
            self.link.ascii(p.ascii_request("L", led, state), lambda line: p.parse_ascii_ack(line, "L"))
        elif self.model == "e-puck2":
            self.leds.set(led, state)
            self.set_speed(*self._speeds)
        else:
            self.link.exchange(p.led_request(led, state), 0)

    def stop(self) -> None:
        """Wheels to zero (ASCII ``S`` also turns the LEDs off)."""
        if self.protocol == "ascii":
            self.link.ascii(p.ascii_request("S"), lambda line: p.parse_ascii_ack(line, "S"))
        else:
            self.set_speed(0, 0)

    def firmware_calibration(self) -> None:
        """ASCII ``K``: the firmware measures its own IR offsets (in RAM: lost at every reset)."""
        self.link.ascii(p.ascii_request("K"), p.parse_ascii_calibration, lines=p.CALIBRATION_LINES,
                        last_timeout=CALIBRATION_TIMEOUT_S)
