"""A sweep over a foreign FMU with every FMI 2 type: each point's Parquet keeps each column's
type (int64, bool, string next to float64)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from orchestrator.cosim import master
from orchestrator.sweep import engine as sw


def test_point_parquet_keeps_column_types(cfmu, tmp_path):
    scen = tmp_path / "types.toml"
    scen.write_text(f'[experiment]\nstop = 0.5\nstep = 0.125\n[components.a]\n'
                    f'fmu = "{cfmu("Types2")}"\n')
    f = tmp_path / "s.toml"
    f.write_text(f'name = "types"\nscenario = "{scen}"\n[axes]\n"a.i_step" = [1, 3]\n')
    s = sw.load(f)
    res = sw.run(s, out=tmp_path / "out", workers=1, outputs=True, progress=False)
    assert list(res.table["status"]) == ["ok", "ok"]
    for p in s.points:
        got = pd.read_parquet(res.out / "points" / f"{p.id}.parquet")
        seq = master.run(p.scenario, list(p.overrides)).frame()
        assert list(got.columns) == list(seq.columns)
        assert got["a.counter"].dtype == np.int64 and got["a.toggle"].dtype == bool
        assert got["a.mode"].dtype == np.int64 and got["a.s_echo"].tolist() == ["hello"] * 5
        assert got["a.y"].dtype == np.float64
        assert got["a.counter"].tolist() == seq["a.counter"].tolist()
        assert got["a.counter"].iloc[-1] == 4 * p.values["a.i_step"]
