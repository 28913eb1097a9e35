"""A virtual Crazyflie team that the real cflib connects to over CRTP/UDP (`cabletrans sitl`).

- `crtp`: packet layout, ports and channels; `vars`: the parameter / log-variable table of
  firmware/include/cabletrans_vars.def; `planner`: the high-level commander's trajectories;
- `robot`: one virtual Crazyflie (CRTP services, commander, watchdog, the C controller);
- `mocap`: the virtual motion-capture stream; `server`: sockets, the paced loop, the log.
"""
