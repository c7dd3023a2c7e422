#!/usr/bin/env python3
"""The comparator of `brainsad bench env`: the official Python TraCI client (PyPI traci,
the version matching SUMO 1.28.0) driving the same scene with the same per-step queries an RL
environment built on it makes: per step, set the ego's speed, step, then for every vehicle in
the scene its position, angle, speed, length and width, the ego's lane, lateral position,
allowed speed and odometer, and the simulation's arrived and colliding vehicle lists. One
command per round trip, as the Python client sends them.

It installs traci with pip into brainsad's cache by itself (once) and re-executes there.
Usage (as brainsad calls it):
  python_traci_env.py --sumo BIN --depart T --radius R --episodes SEED:STEPS,... -- SUMO ARGS
Prints `RESULT <steps> <seconds>` (time spent in the stepped part of the episodes).
"""
import os
import subprocess
import sys
import time

TRACI_VERSION = "1.28.0"


def ensure_venv():
    cache = os.environ.get("BRAINSAD_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "brainsad")
    venv = os.path.join(cache, f"bench-traci-{TRACI_VERSION}")
    py = os.path.join(venv, "bin", "python3")
    if not os.path.exists(os.path.join(venv, ".ok")):
        print(f"installing traci=={TRACI_VERSION} into {venv}", file=sys.stderr)
        subprocess.check_call([sys.executable, "-m", "venv", venv])
        subprocess.check_call([os.path.join(venv, "bin", "pip"), "install", "--quiet",
                               "--disable-pip-version-check", f"traci=={TRACI_VERSION}"])
        open(os.path.join(venv, ".ok"), "w").close()
    if os.path.realpath(sys.prefix) != os.path.realpath(venv):
        os.execv(py, [py] + sys.argv)


def main():
    ensure_venv()
    import traci  # noqa: E402

    argv = sys.argv[1:]
    sep = argv.index("--")
    opts, sumo_args = argv[:sep], argv[sep + 1:]
    o = dict(zip(opts[0::2], opts[1::2]))
    sumo, depart = o["--sumo"], float(o["--depart"])
    episodes = [tuple(int(x) for x in e.split(":")) for e in o["--episodes"].split(",")]

    def args_with_seed(seed):
        a = list(sumo_args)
        i = a.index("--seed")
        a[i + 1] = str(seed)
        return a

    traci.start([sumo] + args_with_seed(episodes[0][0]))
    total_steps, total_secs = 0, 0.0
    for seed, steps in episodes:
        traci.load(args_with_seed(seed))
        traci.simulationStep(depart - 0.1)
        while "ego" not in traci.simulation.getDepartedIDList():
            traci.simulationStep()
        traci.vehicle.setSpeedMode("ego", 32)
        traci.vehicle.setLaneChangeMode("ego", 0)
        speed = traci.vehicle.getSpeed("ego")
        t0 = time.perf_counter()
        for _ in range(steps):
            traci.vehicle.setSpeed("ego", speed)
            traci.simulationStep()
            arrived = traci.simulation.getArrivedIDList()
            traci.simulation.getCollidingVehiclesIDList()
            if "ego" in arrived:
                break
            for v in traci.vehicle.getIDList():
                traci.vehicle.getPosition(v)
                traci.vehicle.getAngle(v)
                traci.vehicle.getSpeed(v)
                traci.vehicle.getLength(v)
                traci.vehicle.getWidth(v)
            traci.vehicle.getLaneID("ego")
            traci.vehicle.getLateralLanePosition("ego")
            traci.vehicle.getAllowedSpeed("ego")
            traci.vehicle.getDistance("ego")
            speed = traci.vehicle.getSpeed("ego")
            total_steps += 1
        total_secs += time.perf_counter() - t0
    traci.close()
    print(f"RESULT {total_steps} {total_secs:.6f}")


if __name__ == "__main__":
    main()
