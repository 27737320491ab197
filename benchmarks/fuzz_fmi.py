"""Seeded random FMI call-sequence fuzzer of the SoftArm FMU (FMI 2.0 and 3.0, CS and ME).

Each sequence instantiates one instance (Co-Simulation or Model Exchange; FMI
3.0 CS with a random eventModeUsed), makes 5..60 random calls in legal and
illegal orders with random values (ordinary, zero, negative, huge, tiny, NaN,
+-inf), saves, restores, serialises and frees FMU states, resets, terminates,
and frees the instance.  The properties checked:

* no crash and no hang (each batch runs in a subprocess with a timeout);
* no call that returns OK (or Warning) hands back a non-finite value: Float64
  outputs, states, derivatives, nominals, directional derivatives and a
  defined next event time.

Run on demand (>= 100,000 sequences):

    python benchmarks/fuzz_fmi.py --sequences 100000 [--workers 8] [--seed 1]
    python benchmarks/fuzz_fmi.py --soak 100000      # RSS over 1e5 CS steps

``tests/test_fmu_fuzz.py`` runs a bounded slice.  The module is importable;
``run_batch`` is what one subprocess runs.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import random
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

OK, WARNING = 0, 1

#: values the fuzzer draws from, besides random ordinary ones
SPECIAL = [0.0, -0.0, 1.0, -1.0, 1e-300, -1e-300, 1e-80, 1e300, -1e300, 1e308, -1e308, 1.7e308,
           5e-324, 1e200, -1e200, 1e10, 1e-9, float("nan"), float("inf"), float("-inf")]


class Violation(AssertionError):
    """A call returned OK with a non-finite value."""


def _value(rng: random.Random, base: float = 0.0) -> float:
    r = rng.random()
    if r < 0.15:
        return rng.choice(SPECIAL)
    if r < 0.75:
        return base * (1.0 + rng.gauss(0.0, 0.3)) + rng.gauss(0.0, 0.1)
    return rng.uniform(-1.0, 1.0) * 10.0 ** rng.uniform(-12, 12)


class _Fuzzer:
    def __init__(self, fmu: Path, seed: int) -> None:
        from fmpy import extract, read_model_description

        self.md = read_model_description(str(fmu))
        self.version = int(self.md.fmiVersion[0])
        self.unzip = extract(str(fmu), tempfile.mkdtemp(prefix="softarm-fuzz-"))
        self.rng = random.Random(seed)
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.floats = [v for v in self.md.modelVariables if v.type in ("Real", "Float64")]
        self.starts = {v.valueReference: float(v.start) if v.start not in (None, "") and " " not in str(v.start)
                       else 0.0 for v in self.floats}
        if self.version == 2:
            self.q_start = [float(self.vars[f"q[{j}]"].start) for j in range(1, 7)]
        else:
            self.q_start = [float(x) for x in str(self.vars["q"].start).split()]
        self.slaves: dict[str, object] = {}
        self.messages = 0
        if self.version == 2:  # a logger that counts (the FMU formats and escapes every message)
            from fmpy import calloc, fmi2, free
            self._callbacks = fmi2.fmi2CallbackFunctions()
            self._logger = fmi2.fmi2CallbackLoggerTYPE(self._log2)
            self._callbacks.logger = self._logger
            self._callbacks.allocateMemory = fmi2.fmi2CallbackAllocateMemoryTYPE(calloc)
            self._callbacks.freeMemory = fmi2.fmi2CallbackFreeMemoryTYPE(free)
        self.calls = 0
        self.statuses = [0] * 5

    def _log2(self, env, name, status, category, message) -> None:  # noqa: ANN001
        self.messages += 1

    def _log3(self, env, status, category, message) -> None:  # noqa: ANN001
        self.messages += 1

    # -- instances -------------------------------------------------------------

    def _slave(self, interface: str):
        if interface not in self.slaves:
            if self.version == 2:
                from fmpy import fmi2
                cls = fmi2.FMU2Slave if interface == "CS" else fmi2.FMU2Model
            else:
                from fmpy import fmi3
                cls = fmi3.FMU3Slave if interface == "CS" else fmi3.FMU3Model
            ident = (self.md.coSimulation if interface == "CS" else self.md.modelExchange).modelIdentifier
            self.slaves[interface] = cls(guid=self.md.guid, unzipDirectory=self.unzip, modelIdentifier=ident,
                                         instanceName="fuzz")
        return self.slaves[interface]

    def _free_instance(self, s) -> None:
        """Free the instance but keep the library loaded (fmpy's freeInstance
        also unloads it, and the slave object is reused for the next sequence)."""
        if self.version == 2:
            s.fmi2FreeInstance(s.component)
        else:
            s.fmi3FreeInstance(s.component)

    def _call(self, fn, *args, **kw):
        from fmpy.fmi1 import FMICallException

        if fn is None:  # not a function of this fmpy class (e.g. doStep of an ME instance)
            return -1, None
        self.calls += 1
        try:
            res = fn(*args, **kw)
        except FMICallException as exc:
            self.statuses[min(int(exc.status), 4)] += 1
            return int(exc.status), None
        self.statuses[OK] += 1
        return OK, res

    @staticmethod
    def _finite(what: str, values) -> None:
        vals = values if isinstance(values, (list, tuple)) else [values]
        for i, x in enumerate(vals):
            if not math.isfinite(float(x)):
                raise Violation(f"{what} returned OK with element {i} = {x!r}")

    # -- one sequence ----------------------------------------------------------

    def sequence(self) -> None:
        rng = self.rng
        interface = rng.choice(["CS", "ME"])
        s = self._slave(interface)
        logging_on = rng.random() < 0.2
        if self.version == 2:
            s.instantiate(loggingOn=logging_on, callbacks=self._callbacks)
        elif interface == "CS":
            s.instantiate(loggingOn=logging_on, eventModeUsed=rng.random() < 0.5, logMessage=self._log3)
        else:
            s.instantiate(loggingOn=logging_on, logMessage=self._log3)
        states: list = []
        blobs: list[bytes] = []
        t = 0.0
        try:
            # mostly a plausible life cycle, with random detours
            plan = []
            if rng.random() < 0.8:
                plan += ["set"] * rng.randint(0, 4) + ["init"]
            plan += [rng.choice(self.ACTIONS) for _ in range(rng.randint(5, 60))]
            for action in plan:
                t = getattr(self, "_do_" + action)(s, interface, states, blobs, t)
        finally:
            for st in states:
                self._call(self._free_state, s, st)
            self._free_instance(s)

    ACTIONS = ["set", "set_input", "set_input", "init", "step", "step", "step", "get", "get", "get_bool",
               "dirder", "me_time", "me_states", "me_der", "me_event", "me_cont", "me_completed",
               "get_state", "set_state", "serialize", "free_state", "reset", "reset", "terminate", "nominals"]

    def _vr_values(self, var, rng, base: float | None = None):
        v = var
        if self.version == 2:
            return [v.valueReference], [_value(rng, self.starts.get(v.valueReference, 0.0) if base is None else base)]
        n = 1
        for d in v.dimensions or []:
            n *= int(d.start) if d.start is not None else int(self.vars[d.variable.name].start)
        return [v.valueReference], [_value(rng, self.starts.get(v.valueReference, 0.0)) for _ in range(n)]

    def _n_elements(self, v) -> int:
        n = 1
        for d in v.dimensions or []:
            n *= int(d.start) if d.start is not None else int(d.variable.start)
        return n

    def _do_set(self, s, interface, states, blobs, t):
        var = self.rng.choice(self.floats)
        vrs, vals = self._vr_values(var, self.rng)
        self._call(getattr(s, "setReal", None) if self.version == 2 else s.setFloat64, vrs, vals)
        return t

    def _do_set_input(self, s, interface, states, blobs, t):
        name = "q_cmd"
        if self.version == 2:
            var = self.vars[f"q_cmd[{self.rng.randint(1, 6)}]"]
        else:
            var = self.vars[name]
        vrs, vals = self._vr_values(var, self.rng)
        self._call(getattr(s, "setReal", None) if self.version == 2 else s.setFloat64, vrs, vals)
        return t

    def _do_init(self, s, interface, states, blobs, t):
        rng = self.rng
        t0 = 0.0 if rng.random() < 0.7 else _value(rng)
        if self.version == 2:
            self._call(getattr(s, "setupExperiment", None), startTime=t0)
            self._call(getattr(s, "enterInitializationMode", None))
        else:
            self._call(getattr(s, "enterInitializationMode", None), startTime=t0)
        self._call(getattr(s, "exitInitializationMode", None))
        if interface == "ME":
            self._do_me_event(s, interface, states, blobs, t0)
            self._call(getattr(s, "enterContinuousTimeMode", None))
        elif self.version == 3 and rng.random() < 0.7:
            self._call(getattr(s, "enterStepMode", None))
        return t0

    def _do_step(self, s, interface, states, blobs, t):
        rng = self.rng
        h = rng.choice([1e-3, 0.02, 0.1, 1.0]) if rng.random() < 0.7 else _value(rng)
        tc = t if rng.random() < 0.9 else _value(rng, t)
        st, res = self._call(getattr(s, "doStep", None), tc, h)
        if st == OK and self.version == 3 and res is not None:
            self._finite("fmi3DoStep lastSuccessfulTime", res[3])
        return t + h if st == OK else t

    def _do_get(self, s, interface, states, blobs, t):
        rng = self.rng
        k = rng.randint(1, 5)
        vars_ = [rng.choice(self.floats) for _ in range(k)]
        if self.version == 2:
            st, res = self._call(getattr(s, "getReal", None), [v.valueReference for v in vars_])
        else:
            n = sum(self._n_elements(v) for v in vars_)
            st, res = self._call(getattr(s, "getFloat64", None), [v.valueReference for v in vars_], nValues=n)
        if st <= WARNING and res is not None:
            self._finite("get " + ",".join(v.name for v in vars_), list(res))
        return t

    def _do_get_bool(self, s, interface, states, blobs, t):
        if self.version == 2:
            self._call(getattr(s, "getBoolean", None), [self.vars[f"saturated[{self.rng.randint(1, 6)}]"].valueReference])
        else:
            self._call(getattr(s, "getBoolean", None), [self.vars["saturated"].valueReference], nValues=6)
        return t

    def _do_dirder(self, s, interface, states, blobs, t):
        rng = self.rng
        outs = [v for v in self.floats if v.causality in ("output", "local")]
        if self.version == 2:
            kn = [self.vars[f"{rng.choice(['q', 'q_cmd'])}[{rng.randint(1, 6)}]"] for _ in range(rng.randint(1, 3))]
            un = [rng.choice(outs) for _ in range(rng.randint(1, 4))]
            seed = [_value(rng, 1.0) for _ in kn]
            st, res = self._call(getattr(s, "getDirectionalDerivative", None), [v.valueReference for v in un],
                                 [v.valueReference for v in kn], seed)
        else:
            kn = [self.vars[rng.choice(["q", "q_cmd"])]]
            un = [rng.choice(outs) for _ in range(rng.randint(1, 3))]
            seed = [_value(rng, 1.0) for _ in range(6)]
            n = sum(self._n_elements(v) for v in un)
            if rng.random() < 0.5:
                st, res = self._call(getattr(s, "getDirectionalDerivative", None), [v.valueReference for v in un],
                                     [v.valueReference for v in kn], seed, nSensitivity=n)
            else:
                aseed = [_value(rng, 1.0) for _ in range(n)]
                st, res = self._call(getattr(s, "getAdjointDerivative", None), [v.valueReference for v in un],
                                     [v.valueReference for v in kn], aseed, nSensitivity=6)
        if st <= WARNING and res is not None:
            self._finite("directional/adjoint derivative", list(res))
        return t

    def _do_me_time(self, s, interface, states, blobs, t):
        if interface != "ME":
            return t
        tn = t + abs(_value(self.rng, 0.01)) if self.rng.random() < 0.8 else _value(self.rng)
        st, _ = self._call(getattr(s, "setTime", None), tn)
        return tn if st == OK else t

    def _do_me_states(self, s, interface, states, blobs, t):
        if interface != "ME":
            return t
        import ctypes
        x = [_value(self.rng, xi) if self.rng.random() < 0.5 else xi for xi in self.q_start]
        arr = (ctypes.c_double * 6)(*x)
        self._call(getattr(s, "setContinuousStates", None), arr, 6)
        return t

    def _do_me_der(self, s, interface, states, blobs, t):
        if interface != "ME":
            return t
        import ctypes
        for fn in (getattr(s, "getDerivatives" if self.version == 2 else "getContinuousStateDerivatives"),
                   s.getContinuousStates):
            arr = (ctypes.c_double * 6)()
            st, _ = self._call(fn, arr, 6)
            if st <= WARNING:
                self._finite(fn.__name__, arr[:])
        return t

    def _do_nominals(self, s, interface, states, blobs, t):
        if interface != "ME":
            return t
        import ctypes
        arr = (ctypes.c_double * 6)()
        st, _ = self._call(getattr(s, "getNominalsOfContinuousStates", None), arr, 6)
        if st <= WARNING:
            self._finite("getNominalsOfContinuousStates", arr[:])
        return t

    def _do_me_event(self, s, interface, states, blobs, t):
        fn = getattr(s, "newDiscreteStates" if self.version == 2 else "updateDiscreteStates", None)
        st, res = self._call(fn)
        if st <= WARNING and res is not None and res[4]:
            self._finite("next event time", res[5])
        return t

    def _do_me_cont(self, s, interface, states, blobs, t):
        if self.rng.random() < 0.5:
            self._call(getattr(s, "enterEventMode", None))
        if interface == "ME":
            self._call(getattr(s, "enterContinuousTimeMode", None))
        elif self.version == 3:
            self._call(getattr(s, "enterStepMode", None))
        return t

    def _do_me_completed(self, s, interface, states, blobs, t):
        if interface == "ME":
            self._call(getattr(s, "completedIntegratorStep", None))
        return t

    def _get_state(self, s):
        return s.getFMUstate() if self.version == 2 else s.getFMUState()

    def _set_state(self, s, st):
        return s.setFMUstate(st) if self.version == 2 else s.setFMUState(st)

    def _free_state(self, s, st):
        return s.freeFMUstate(st) if self.version == 2 else s.freeFMUState(st)

    def _do_get_state(self, s, interface, states, blobs, t):
        st, res = self._call(self._get_state, s)
        if st == OK:
            states.append(res)
        return t

    def _do_set_state(self, s, interface, states, blobs, t):
        if states:
            self._call(self._set_state, s, self.rng.choice(states))
        return t

    def _do_serialize(self, s, interface, states, blobs, t):
        rng = self.rng
        if states and rng.random() < 0.5:
            st, data = self._call(getattr(s, "serializeFMUState", None), rng.choice(states))
            if st == OK:
                blobs.append(bytes(data))
        elif blobs:
            data = bytearray(rng.choice(blobs))
            if rng.random() < 0.3:  # corrupt one byte
                data[rng.randrange(len(data))] = rng.randrange(256)
            st, res = self._call(getattr(s, "deserializeFMUState", None), bytes(data))
            if st == OK:
                states.append(res)
        return t

    def _do_free_state(self, s, interface, states, blobs, t):
        if states:
            self._call(self._free_state, s, states.pop(self.rng.randrange(len(states))))
        return t

    def _do_reset(self, s, interface, states, blobs, t):
        self._call(getattr(s, "reset", None))
        return 0.0

    def _do_terminate(self, s, interface, states, blobs, t):
        self._call(getattr(s, "terminate", None))
        return t


def run_batch(fmu: str, seed: int, n: int) -> dict:
    """Run n sequences of one seed in this process; a summary dict."""
    fz = _Fuzzer(Path(fmu), seed)
    t0 = time.perf_counter()
    for _ in range(n):
        fz.sequence()
    return {"sequences": n, "calls": fz.calls, "statuses": fz.statuses, "seconds": time.perf_counter() - t0}


def soak(fmu: str, steps: int) -> dict:
    """steps CS steps with outputs read and an FMU state saved/freed every step;
    RSS after 10 % and at the end."""
    fz = _Fuzzer(Path(fmu), 0)
    s = fz._slave("CS")
    if fz.version == 2:
        s.instantiate(callbacks=fz._callbacks)
    else:
        s.instantiate(logMessage=fz._log3)
    if fz.version == 2:
        s.setupExperiment(startTime=0.0)
    s.enterInitializationMode() if fz.version == 2 else s.enterInitializationMode(startTime=0.0)
    s.exitInitializationMode()
    outs = [v for v in fz.floats if v.causality == "output"]
    vrs = [v.valueReference for v in outs]
    n_out = sum(fz._n_elements(v) for v in outs)
    q_cmd = fz.vars["q_cmd[1]" if fz.version == 2 else "q_cmd"].valueReference

    def rss_kib() -> int:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") // 1024

    rss = []
    dt = 1e-3
    for k in range(steps):
        u = 0.5 + 0.4 * math.sin(k * dt)
        if fz.version == 2:
            s.setReal([q_cmd], [u])
        else:
            s.setFloat64([q_cmd], [u] + fz.q_start[1:])
        s.doStep(k * dt, dt)
        vals = s.getReal(vrs) if fz.version == 2 else s.getFloat64(vrs, nValues=n_out)
        fz._finite("soak outputs", list(vals))
        st = fz._get_state(s)
        fz._free_state(s, st)
        if k + 1 in (steps // 10, steps):
            rss.append(rss_kib())
    s.terminate()
    s.freeInstance()
    return {"steps": steps, "rss_kib_at_10pct": rss[0], "rss_kib_at_end": rss[-1],
            "rss_growth_kib": rss[-1] - rss[0]}


def run_subprocess(fmu: str, seed: int, n: int, timeout: float = 300.0,
                   env: dict | None = None) -> dict:
    """run_batch in a fresh interpreter: a crash or hang is reported, not raised."""
    code = ("import json, sys; sys.path.insert(0, %r); import fuzz_fmi; "
            "print(json.dumps(fuzz_fmi.run_batch(%r, %d, %d)))" % (str(Path(__file__).parent), fmu, seed, n))
    try:
        p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout,
                           env=env, errors="replace")
    except subprocess.TimeoutExpired:
        return {"seed": seed, "error": f"hang: no result after {timeout} s"}
    if p.returncode != 0:
        return {"seed": seed, "error": f"exit {p.returncode}", "stderr": p.stderr[-4000:]}
    res = json.loads(p.stdout.strip().splitlines()[-1])
    res["seed"] = seed
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sequences", type=int, default=100_000, help="per FMI version")
    ap.add_argument("--batch", type=int, default=2000, help="sequences per subprocess")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--fmi", choices=["2", "3", "all"], default="all")
    ap.add_argument("--soak", type=int, default=0, help="run a soak of this many CS steps instead")
    args = ap.parse_args(argv)
    from softarm_fmu.fmu.build import build_fmu

    versions = [2, 3] if args.fmi == "all" else [int(args.fmi)]
    fmus = {v: str(build_fmu(v)) for v in versions}
    if args.soak:
        for v in versions:
            print(f"FMI {v}.0 soak:", json.dumps(soak(fmus[v], args.soak)))
        return 0
    failures = 0
    for v in versions:
        n_batches = -(-args.sequences // args.batch)
        seeds = [args.seed * 1_000_003 + 7919 * v + i for i in range(n_batches)]
        t0 = time.perf_counter()
        with ThreadPoolExecutor(args.workers) as pool:
            results = list(pool.map(lambda sd: run_subprocess(fmus[v], sd, args.batch), seeds))
        bad = [r for r in results if "error" in r]
        good = [r for r in results if "error" not in r]
        failures += len(bad)
        statuses = [sum(r["statuses"][i] for r in good) for i in range(5)]
        print(f"FMI {v}.0: {sum(r['sequences'] for r in good)} sequences, {sum(r['calls'] for r in good)} calls "
              f"(OK {statuses[0]}, Warning {statuses[1]}, Discard {statuses[2]}, Error {statuses[3]}, "
              f"Fatal {statuses[4]}), {len(bad)} failed batches, {time.perf_counter() - t0:.1f} s wall")
        for r in bad:
            print(f"  seed {r['seed']}: {r['error']}\n{r.get('stderr', '')}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
