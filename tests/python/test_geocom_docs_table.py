"""docs/geocom.md's table of every procedure served is the server's own: the same names and
numbers, under the module that serves them (read from the instrument's handler tables)."""

import pathlib
import re

import rtsceres
from rtsceres.geocom import instrument

DOC = pathlib.Path(__file__).resolve().parents[2] / "docs" / "geocom.md"
CAMERA = rtsceres.CameraIntrinsics(fu=300.0, fv=300.0, cu=31.5, cv=23.5, skew=0.0, width=64, height=48)


def _documented():
    text = DOC.read_text(encoding="utf-8")
    section = text[text.index("### Every procedure served"):]
    section = section[:section.index("\n###", 1)]
    out = {}
    for row in re.findall(r"^\| `(rpc_\w+)` \|[^|]*\|(.*)\|$", section, flags=re.M):
        module, cells = row
        out[module] = {(name, int(rpc)) for name, rpc in re.findall(r"`(\w+)` (\d+)", cells)}
    return out


def _served():
    s = instrument.ServedInstrument(rtsceres.VirtualRTS(camera=CAMERA))
    out = {}
    for rpcs in instrument._SUBSYSTEMS:   # a later table's entry replaces an earlier one's
        for rpc, entry in rpcs(s).items():
            for procedures in out.values():
                procedures.discard((s._table[rpc][0], rpc))
            out.setdefault(rpcs.__module__.rsplit(".", 1)[1], set()).add((entry[0], rpc))
    assert {p for ps in out.values() for p in ps} == {(e[0], rpc) for rpc, e in s._table.items()}
    return out


def test_the_docs_table_lists_every_procedure_served_and_no_other():
    documented, served = _documented(), _served()
    assert documented.keys() == served.keys()
    for module in served:
        assert documented[module] == served[module], module
