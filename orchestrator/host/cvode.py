"""CVode (SUNDIALS 7, the libraries fmpy ships in ``fmpy.sundials``) for one ME component.

fmpy's own ``CVodeSolver`` takes one relative tolerance and derives the absolute ones from the
state nominals; this thin wrapper of the raw API adds what a master needs on top: an absolute
tolerance per state, a maximum internal step, a stop time per call (CVode never steps past a
communication point or a time event), reinitialization after a discontinuity and the solver's
counters. The right-hand side and root functions are Python callables receiving the time and
the *addresses* of the state, derivative and root arrays (ints), so the caller passes them
straight to the FMU's C functions.

BDF with Newton iteration and a dense direct linear solver (difference-quotient Jacobian): the
frame's modes make the system mildly stiff, and fmpy and OMSimulator default to BDF too.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable
from ctypes import POINTER, byref, c_double, c_int, c_long, c_void_p

import numpy as np
from fmpy.sundials import (
    CV_BDF,
    SUN_COMM_NULL,
    CVodeCreate,
    CVodeFree,
    CVodeInit,
    CVodeReInit,
    CVodeRootInit,
    CVodeSetLinearSolver,
    CVodeSetMaxNumSteps,
    CVodeSetMaxStep,
    CVodeSetNoInactiveRootWarn,
    CVodeSVtolerances,
    N_VNew_Serial,
    SUNContext_Create,
    SUNContext_PushErrHandler,
    SUNDenseMatrix,
    SUNErrHandlerFn,
    SUNLinSol_Dense,
)
from fmpy.sundials.libraries import sundials_core, sundials_cvode

from orchestrator.errors import MdofError

CV_SUCCESS, CV_TSTOP_RETURN, CV_ROOT_RETURN, CV_NORMAL = 0, 1, 2, 1
#: what CVode's negative flags mean (the ones an FMU can provoke)
_FLAGS = {-1: "too much work (mxstep internal steps before the stop time)",
          -2: "too much accuracy requested", -3: "repeated error test failures",
          -4: "repeated convergence failures", -8: "the right-hand side failed",
          -10: "repeated recoverable right-hand side failures",
          -12: "the root function failed"}

_RHS = ctypes.CFUNCTYPE(c_int, c_double, c_void_p, c_void_p, c_void_p)
_ROOT = ctypes.CFUNCTYPE(c_int, c_double, c_void_p, c_void_p, c_void_p)


def bind(lib: ctypes.CDLL, name: str, argtypes: list, restype: object = c_int):
    """``lib``'s function ``name`` as a new ctypes object with these argument and result types."""
    f = lib[name]  # a new function object: fmpy's bindings keep their own argtypes
    f.argtypes, f.restype = argtypes, restype
    return f


_data = bind(sundials_core, "N_VGetArrayPointer", [c_void_p], c_void_p)
_init = bind(sundials_cvode, "CVodeInit", [c_void_p, _RHS, c_double, c_void_p])
_root_init = bind(sundials_cvode, "CVodeRootInit", [c_void_p, c_int, _ROOT])
_set_stop = bind(sundials_cvode, "CVodeSetStopTime", [c_void_p, c_double])
_cvode = bind(sundials_cvode, "CVode", [c_void_p, c_double, c_void_p, POINTER(c_double), c_int])
_root_info = bind(sundials_cvode, "CVodeGetRootInfo", [c_void_p, c_void_p])
_counters = {k: bind(sundials_cvode, f"CVodeGetNum{k}", [c_void_p, POINTER(c_long)])
             for k in ("Steps", "RhsEvals", "GEvals", "ErrTestFails")}
del CVodeInit, CVodeRootInit  # the bindings above take plain addresses


class Cvode:
    """One CVode integrator of ``nx`` states with ``nz`` root functions.

    Parameters
    ----------
    nx, nz : int
        Numbers of states and of root functions (event indicators). ``nx = 0`` integrates one
        dummy state (x' = 0), as fmpy does, so that time and root finding still run.
    rhs : callable
        ``rhs(t, x_addr, dx_addr) -> int``: the derivatives at ``t``; 0 ok, < 0 stop.
    roots : callable
        ``roots(t, x_addr, z_addr) -> int``: the root functions.
    t0, x0 : float, array
        Start time and states.
    rtol : float
        Relative tolerance.
    atol : array
        Absolute tolerance per state.
    max_step : float
        Largest internal step (inf: none).
    max_steps : int
        Internal steps allowed per :meth:`advance`.
    """

    def __init__(self, nx: int, nz: int, rhs: Callable[[float, int, int], int],
                 roots: Callable[[float, int, int], int], t0: float, x0: np.ndarray,
                 rtol: float, atol: np.ndarray, max_step: float = np.inf,
                 max_steps: int = 100000) -> None:
        self.dummy = nx == 0
        addr: dict[int, int] = {}  # N_Vector -> its data: CVode's vectors keep their arrays

        def _addr(v: int) -> int:
            addr[v] = _data(v)
            return addr[v]

        self.nx, self.nz = max(nx, 1), nz
        self.error: str | None = None
        ctx = c_void_p()
        self._check(SUNContext_Create(SUN_COMM_NULL, byref(ctx)), "SUNContext_Create")
        self.ctx = ctx
        self.x = N_VNew_Serial(self.nx, ctx)
        self.atol = N_VNew_Serial(self.nx, ctx)
        self.x_addr = _data(self.x)
        self.xv = np.ctypeslib.as_array(ctypes.cast(_data(self.x), POINTER(c_double)),
                                        (self.nx,))
        self.atolv = np.ctypeslib.as_array(ctypes.cast(_data(self.atol), POINTER(c_double)),
                                           (self.nx,))
        self.mem = CVodeCreate(CV_BDF, ctx)
        if not self.mem:
            raise MdofError("CVodeCreate failed")
        if self.dummy:
            self._rhs = _RHS(lambda t, y, yd, u: (ctypes.memset(_data(yd), 0, 8), 0)[1])
        else:
            self._rhs = _RHS(lambda t, y, yd, u: rhs(t, addr.get(y) or _addr(y),
                                                     addr.get(yd) or _addr(yd)))
        self._root = _ROOT(lambda t, y, g, u: roots(t, addr.get(y) or _addr(y), g))
        self._eh = SUNErrHandlerFn(self._on_error)
        self.xv[:] = 1.0 if self.dummy else x0
        self._check(_init(self.mem, self._rhs, t0, self.x), "CVodeInit")
        self.set_tolerances(rtol, np.ones(1) if self.dummy else atol)
        if nz:
            self._check(_root_init(self.mem, nz, self._root), "CVodeRootInit")
        self.A = SUNDenseMatrix(self.nx, self.nx, ctx)
        self.LS = SUNLinSol_Dense(self.x, self.A, ctx)
        self._check(CVodeSetLinearSolver(self.mem, self.LS, self.A), "CVodeSetLinearSolver")
        self._check(CVodeSetMaxStep(self.mem, float(max_step) if np.isfinite(max_step)
                                    else 0.0), "CVodeSetMaxStep")
        self._check(CVodeSetMaxNumSteps(self.mem, int(max_steps)), "CVodeSetMaxNumSteps")
        self._check(CVodeSetNoInactiveRootWarn(self.mem), "CVodeSetNoInactiveRootWarn")
        self._check(SUNContext_PushErrHandler(ctx, self._eh, None), "SUNContext_PushErrHandler")
        self.tret = c_double(t0)
        self._tref = byref(self.tret)
        self.total = dict.fromkeys(_counters, 0)
        self.found = np.zeros(max(nz, 1), dtype=np.int32)
        self._found_p = self.found.ctypes.data

    def _on_error(self, line, func, file, msg, code, user, ctx) -> None:
        text = msg.decode(errors="replace") if isinstance(msg, bytes) else str(msg)
        self.error = f"{func.decode() if isinstance(func, bytes) else func}: {text}"

    @staticmethod
    def _check(flag: int, what: str) -> None:
        if flag != CV_SUCCESS:
            raise MdofError(f"{what} failed (flag {flag})")

    def set_tolerances(self, rtol: float, atol: np.ndarray) -> None:
        self.atolv[:] = atol
        self._check(CVodeSVtolerances(self.mem, rtol, self.atol), "CVodeSVtolerances")

    def reinit(self, t: float, x: np.ndarray | None) -> None:
        """Restart at ``t`` from ``x`` (after an event or an input change): order 1 again."""
        if x is not None and not self.dummy:
            self.xv[:] = x
        for k, n in self._since_init().items():
            self.total[k] += n
        self._check(CVodeReInit(self.mem, t, self.x), "CVodeReInit")

    def advance(self, t_stop: float) -> tuple[int, float]:
        """Integrate to ``t_stop`` (never past it); (flag, time reached). Flag
        :data:`CV_ROOT_RETURN`: a root was found (:attr:`found` says which; direction
        ±1); negative: failure (:meth:`failure`). The states at the time reached are in
        :attr:`xv`."""
        self._check(_set_stop(self.mem, t_stop), "CVodeSetStopTime")
        flag = _cvode(self.mem, t_stop, self.x, self._tref, CV_NORMAL)
        if flag == CV_ROOT_RETURN:
            _root_info(self.mem, self._found_p)
        return flag, self.tret.value

    def failure(self, flag: int) -> str:
        why = _FLAGS.get(flag, f"flag {flag}")
        return f"CVode failed: {why}" + (f" ({self.error})" if self.error else "")

    def _since_init(self) -> dict[str, int]:
        out = {}
        v = c_long()
        for k, f in _counters.items():
            f(self.mem, byref(v))
            out[k] = int(v.value)
        return out

    def counters(self) -> dict[str, int]:
        """Internal steps, right-hand side and root function evaluations and error test
        failures since the solver was created (CVodeReInit zeroes CVode's own counters: they
        are accumulated here)."""
        now = self._since_init()
        return {k: self.total[k] + now[k] for k in now}

    def free(self) -> None:
        if self.mem:
            CVodeFree(byref(c_void_p(self.mem)))
            self.mem = None

