"""A session's recordings as results and as CSV files."""

from __future__ import annotations

import io

import numpy as np

from ..sim.result import SimResult
from .session import LabSession, Recording


def recording_result(rec: Recording, session: LabSession) -> SimResult:
    """A recording as a :class:`SimResult`, so it has exactly the columns of ``trace.csv``."""
    table = rec.table()
    na, nu, nl = len(rec.actuator_state_names), len(rec.input_names), len(rec.log_names)
    c = 0

    def take(n: int) -> np.ndarray:
        nonlocal c
        block = table[:, c : c + n]
        c += n
        return block

    time_ = take(1)[:, 0]
    states = take(4)
    act = take(na)
    force = take(1)[:, 0]
    force_cmd = take(1)[:, 0]
    inputs = take(nu)
    reference = take(5)
    disturbance = take(2)
    meas = take(2)
    est = take(4)
    logs_block = take(nl)
    return SimResult(
        time=time_,
        states=states,
        actuator_states=act,
        force=force,
        force_cmd=force_cmd,
        inputs=inputs,
        reference=reference,
        disturbance=disturbance,
        measurements=meas,
        estimates=est,
        controller_log={name: logs_block[:, i] for i, name in enumerate(rec.log_names)},
        actuator_state_names=rec.actuator_state_names,
        input_names=rec.input_names,
        params=session.rig,
        info={"controller": rec.controller, "rig": rec.rig, "source": "cartseesaw lab"},
    )


LAB_CSV_NAMES = {"tau_ref": "force_ref"}
"""Columns the lab's CSV names for what they are: the reference's τ* is a force [N]."""


def recording_csv(rec: Recording, session: LabSession) -> str:
    """The recording as CSV: ``trace.csv``'s columns and number format, with units.

    Each header name carries its SI unit (``r [m]``), t runs from 0 at the start of the
    recording, and ``tau_ref`` is named ``force_ref`` (the feed-forward holding force τ*).
    """
    from ..io.runfolder import TRACE_FORMAT, trace_table
    from ..signals import unit_of

    names, table = trace_table(recording_result(rec, session))
    if table.shape[0]:
        table[:, 0] -= table[0, 0]
    header = []
    for name in names:
        unit = unit_of(name)
        label = LAB_CSV_NAMES.get(name, name)
        header.append(f"{label} [{unit}]" if unit else label)
    buf = io.StringIO()
    np.savetxt(buf, table, delimiter=",", header=",".join(header), comments="", fmt=TRACE_FORMAT)
    return buf.getvalue()
