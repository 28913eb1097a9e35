"""`cabletrans fly`: the spec's team on real Crazyflies (or the SITL) through cflib.

- `layout`: robot ids, the parameters uploaded from the spec, URIs;
- `mocap`: motion-capture sources (the SITL's stream, real systems through `motioncapture`)
  and the packed external positions sent to the robots;
- `telemetry`: cflib log blocks -> the MCAP log contract;
- `run`: connect, preflight, the flight phases and the safety supervisor.
"""
