"""The report's published numbers (NCEER-88-0025), in its own units: one home for the report job,
the controllers' documentation and the tests. No model reads them; they are what the models are
compared with.
"""

from __future__ import annotations

from typing import Any

#: Table 5-I, identified modal properties of the frame (Hz, % of critical).
TABLE_5_I = {"frequency_hz": [2.24, 6.83, 11.53], "damping_pct": [1.62, 0.39, 0.36]}

#: Table 5-II, in the report's units (in/in and in s/in); u = -G [x1, x2, x3, v1, v2, v3].
TABLE_5_II = {
    3: {"gain": [0.1857, -0.1571, 0.0641, 0.0171, 0.0021, 0.0055],
        "frequency_hz": [2.28, 6.94, 11.56], "damping_pct": [12.77, 12.27, 5.45], "delay": 0.035},
    1: {"gain": [0.0056, 0.0123, 0.0157, 0.0027, 0.0059, 0.0076],
        "frequency_hz": [2.28, 6.83, 11.53], "damping_pct": [12.77, 0.39, 0.36], "delay": 0.088},
}


#: Table 5-III (experimental), report units: per floor, peak relative displacement (in), story
#: drift (in), absolute acceleration (g); the report's reductions (%), its efficiencies per
#: response (%) and the peak control force (% of the 6250 lb weight).
TABLE_5_III: dict[str, dict[str, Any]] = {
    "uncontrolled": {"x": [0.2134, 0.4594, 0.6323], "drift": [0.2134, 0.2621, 0.1787],
                     "a": [0.1576, 0.2210, 0.3223]},
    "open": {"x": [0.1444, 0.3324, 0.4623], "drift": [0.1444, 0.1952, 0.1299],
             "a": [0.1156, 0.1605, 0.2373],
             "red": {"x": [33.3, 27.6, 26.9], "drift": [33.3, 25.5, 27.4],
                     "a": [26.6, 27.4, 26.4]},
             "eff": {"x": 29.3, "drift": 28.7, "a": 26.8}, "force_pct": 2.20},
    "open-closed": {"x": [0.1370, 0.2898, 0.4060], "drift": [0.1370, 0.1694, 0.1162],
                    "a": [0.1146, 0.1576, 0.2129],
                    "red": {"x": [35.8, 36.9, 35.8], "drift": [35.8, 35.4, 35.0],
                            "a": [27.3, 28.6, 33.9]},
                    "eff": {"x": 36.2, "drift": 35.4, "a": 29.9}, "force_pct": 3.84},
    "closed": {"x": [0.1255, 0.2978, 0.4189], "drift": [0.1255, 0.1777, 0.1216],
               "a": [0.0990, 0.1468, 0.2256],
               "red": {"x": [41.2, 35.2, 33.7], "drift": [41.2, 32.2, 32.0],
                       "a": [37.2, 33.6, 30.0]},
               "eff": {"x": 36.7, "drift": 35.1, "a": 33.6}, "force_pct": 2.88},
}
