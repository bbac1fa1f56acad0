"""The NI-DAQmx rig: two potentiometer inputs, the valve and transducer outputs, NI's watchdog.

The boundary with the driver is kept thin. :class:`NidaqRig` does everything that can be tested
without hardware (calibration, clipping, the safe state, the software disturbance, closing in
order); :class:`NidaqIO` is the only code that calls ``nidaqmx``, and it does four things: open
the tasks, read the input voltages, write the output voltages, reset the watchdog timer.

Timing: with ``timing = "hardware"`` the input task runs hardware-timed single-point at 1/period
and the output task follows the input's sample clock, so :meth:`NidaqRig.read` returns once per
sample clock tick and paces the loop. A board or driver that refuses hardware-timed single point
falls back to software timing: on-demand reads and writes, paced by the runner's own absolute
deadlines (the reason is kept in :attr:`NidaqIO.fallback_reason` and the run metadata).

The watchdog task drives both outputs to their ``safe_volts`` if the loop stops resetting it for
``watchdog_timeout``: a hung or killed process leaves the rig safe.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from ..errors import DependencyNotInstalled
from .base import AbstractRig, Reading, RigError
from .config import Channel, NidaqConfig

DRIVER_HINT = (
    "install the NI-DAQmx driver from ni.com (Linux: the ni-daqmx package of NI's repository) "
    "and check the device with NI MAX or 'nidaqmxconfig --export'"
)


def import_nidaqmx() -> Any:
    """Import ``nidaqmx`` (the ``daq`` extra), or say how to install it."""
    try:
        import nidaqmx
        import nidaqmx.system.watchdog  # noqa: F401 - used through the package
    except ImportError:
        raise DependencyNotInstalled(
            "nidaqmx is not installed; it comes with the 'daq' extra: pip install 'cartseesaw[daq]'"
        ) from None
    return nidaqmx


class NidaqIO:
    """The four things the rig asks of NI-DAQmx. Opens all its tasks or none."""

    def __init__(self, config: NidaqConfig) -> None:
        nidaqmx = import_nidaqmx()
        from nidaqmx import constants
        from nidaqmx.system.watchdog import AOExpirationState, WatchdogTask

        errors = nidaqmx.errors
        not_found = getattr(errors, "DaqNotFoundError", ())  # not a DaqError: catch it by name
        daq_error = getattr(errors, "DaqError", ())
        self.config = config
        self.hardware_timed = False
        self.fallback_reason = ""
        self._tasks: list[Any] = []
        terminals = {
            "default": constants.TerminalConfiguration.DEFAULT,
            "rse": constants.TerminalConfiguration.RSE,
            "nrse": constants.TerminalConfiguration.NRSE,
            "diff": constants.TerminalConfiguration.DIFF,
            "pseudo_diff": constants.TerminalConfiguration.PSEUDO_DIFF,
        }
        try:
            self._ai = self._open(nidaqmx.Task("cartseesaw-ai"))
            for ch in config.inputs:
                self._ai.ai_channels.add_ai_voltage_chan(
                    ch.physical,
                    min_val=ch.min_volts,
                    max_val=ch.max_volts,
                    terminal_config=terminals[ch.terminal],
                )
            self._ao = self._open(nidaqmx.Task("cartseesaw-ao"))
            for ch in config.outputs:
                self._ao.ao_channels.add_ao_voltage_chan(
                    ch.physical, min_val=ch.min_volts, max_val=ch.max_volts
                )
            if config.timing == "hardware":
                try:
                    rate = 1.0 / config.period
                    hwtsp = constants.AcquisitionType.HW_TIMED_SINGLE_POINT
                    self._ai.timing.cfg_samp_clk_timing(rate, sample_mode=hwtsp)
                    self._ao.timing.cfg_samp_clk_timing(
                        rate, source=f"/{config.device}/ai/SampleClock", sample_mode=hwtsp
                    )
                    self.hardware_timed = True
                except daq_error as exc:
                    self.fallback_reason = f"hardware-timed single point refused: {exc}"
            self._wd = self._open(
                WatchdogTask(config.device, "cartseesaw-watchdog", config.watchdog_timeout)
            )
            self._wd.cfg_watchdog_ao_expir_states(
                [
                    AOExpirationState(
                        physical_channel=ch.physical,
                        expiration_state=float(ch.safe_volts),
                        output_type=constants.WatchdogAOExpirState.VOLTAGE,
                    )
                    for ch in config.outputs
                ]
            )
        except not_found:
            self.close()
            raise RigError(f"NI-DAQmx driver not found; {DRIVER_HINT}") from None
        except daq_error as exc:
            self.close()
            raise RigError(f"NI-DAQmx refused the rig configuration: {exc}") from None
        except BaseException:
            self.close()
            raise

    def _open(self, task: Any) -> Any:
        self._tasks.append(task)
        return task

    def start(self, safe_volts: list[float]) -> None:
        """Write the safe voltages, then start the outputs, the inputs and the watchdog."""
        if not self.hardware_timed:
            self._ao.write(safe_volts)
        self._ao.start()
        if self.hardware_timed:
            self._ao.write(safe_volts)
        self._ai.start()
        self._wd.start()

    def read(self) -> list[float]:
        """One sample of every input [V] (blocks until the sample clock when hardware timed)."""
        values = self._ai.read(timeout=self.config.read_timeout)
        return list(values) if isinstance(values, (list, tuple)) else [values]

    def write(self, volts: list[float]) -> None:
        """Set every output [V]."""
        self._ao.write(volts)

    def kick(self) -> None:
        """Reset the watchdog timer."""
        self._wd.reset_timer()

    def close(self) -> None:
        """Stop and close every task opened, the watchdog first, outputs last."""
        while self._tasks:
            task = self._tasks.pop()
            try:
                task.close()
            except Exception:  # noqa: BLE001 - close the rest whatever happens
                pass


class NidaqRig(AbstractRig):
    """The real rig through NI-DAQmx (see the module docstring).

    Parameters
    ----------
    config : NidaqConfig
        The ``[nidaq]`` table of the rig configuration.
    io_factory : callable
        Builds the driver boundary from the config; :class:`NidaqIO` unless testing.
    zeros : (float, float)
        The software's zero correction [m, rad] (``position_zero``, ``angle_zero`` from a
        homing run or a ``fitted.toml``), subtracted from the calibrated readings as
        :func:`cartseesaw.sensors.measure` does on the simulated rigs. The raw volts are kept.
    """

    name = "nidaq"
    has_truth = False
    channels_flicker = True

    def __init__(
        self,
        config: NidaqConfig,
        io_factory: Callable[[NidaqConfig], Any] = NidaqIO,
        zeros: tuple[float, float] = (0.0, 0.0),
    ) -> None:
        self.config = config
        self.zeros = (float(zeros[0]), float(zeros[1]))
        self._inputs: list[Channel] = config.inputs
        self._outputs: list[Channel] = config.outputs
        self._valve, self._transducer = self._outputs
        self.has_supply_pressure = "supply_pressure" in config.channels
        self._safe_volts = [float(ch.safe_volts) for ch in self._outputs]
        lo = self._valve.calibration.to_si(self._valve.min_volts)
        hi = self._valve.calibration.to_si(self._valve.max_volts)
        self.force_limit = min(abs(lo), abs(hi))
        self._transducer_volts = self._clip(
            self._transducer, self._transducer.calibration.to_volts(self._transducer.setpoint)
        )
        self._cart_force = 0.0
        self._last_force = 0.0
        self._safe = False
        self._closed = False
        self._io = io_factory(config)
        self.paces_loop = bool(getattr(self._io, "hardware_timed", False))

    @staticmethod
    def _clip(ch: Channel, volts: float) -> float:
        return min(max(volts, ch.min_volts), ch.max_volts)

    def start(self, t0: float) -> None:
        """Start the tasks with the outputs at their safe voltages."""
        self._io.start(list(self._safe_volts))

    def read(self) -> Reading:
        """Read the potentiometers (and the supply pressure), calibrate them, apply the zeros."""
        volts = self._io.read()
        if len(volts) != len(self._inputs):
            raise RigError(f"NI-DAQmx returned {len(volts)} inputs, expected {len(self._inputs)}")
        raw = np.array(volts[:2], dtype=float)
        y = np.array(
            [
                self._inputs[0].calibration.to_si(raw[0]) - self.zeros[0],
                self._inputs[1].calibration.to_si(raw[1]) - self.zeros[1],
            ]
        )
        supply = math.nan
        if self.has_supply_pressure:
            supply = self.config.channels["supply_pressure"].calibration.to_si(float(volts[2]))
        return Reading(
            y=y,
            raw=raw,
            supply_pressure=supply,
            force=self._last_force,
            disturbance=np.array([0.0, self._cart_force]),
            safe=self._safe,
        )

    def output_volts(self, force: float) -> list[float]:
        """The valve and transducer voltages for a force command [N] (clipped to their ranges)."""
        valve = self._clip(self._valve, self._valve.calibration.to_volts(force + self._cart_force))
        return [valve, self._transducer_volts]

    def write(self, force: float) -> None:
        """Write the valve and transducer voltages and reset the watchdog."""
        if self._safe:
            return
        self._io.write(self.output_volts(force))
        self._last_force = float(force)
        self._io.kick()

    def set_disturbance(self, load_torque: float, cart_force: float) -> None:
        """Add ``cart_force`` [N] to every command; a load torque must be applied by hand."""
        if load_torque != 0.0:
            raise RigError("a load torque on the real seesaw must be applied by hand")
        self._cart_force = float(cart_force)

    def safe_state(self) -> None:
        """Write the safe voltages (latched); the watchdog would do the same if we could not."""
        self._safe = True
        self._last_force = 0.0
        if not self._closed:
            self._io.write(list(self._safe_volts))

    def close(self) -> None:
        """Safe state, then close every task."""
        if self._closed:
            return
        try:
            self.safe_state()
        finally:
            self._closed = True
            self._io.close()

    def describe(self) -> dict[str, Any]:
        """The channel map and timing for the run metadata."""
        return {
            "rig": self.name,
            "device": self.config.device,
            "timing": "hardware" if self.paces_loop else "software",
            "fallback_reason": getattr(self._io, "fallback_reason", ""),
            "channels": {role: ch.physical for role, ch in self.config.channels.items()},
        }
