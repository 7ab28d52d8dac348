"""Simulated time as an integer count of 0.2 ms ticks (the current-loop period).

Time is never accumulated in floating point: a sample's time is ``tick * TICK_NS``.
A block with period P ticks runs at tick k when ``k % P == 0`` (all offsets are 0).

Update order at a tick where several blocks are due (the ROS graph follows it too):

1. plant: sense state Y(t_k) -> encoder counts, current A/D codes
2. main controller   (k % 80 == 0)  -> position setpoint for the next 16 ms
3. axis controller   (k %  8 == 0)  -> speed command (D/A)
4. servo speed loop  (k %  5 == 0)  -> current command I_d
5. servo current loop (every tick)  -> V_d, PWM switching schedule for [t_k, t_k+1)
6. plant: integrate Y over the schedule's fine time intervals -> Y(t_k+1)
"""

from __future__ import annotations

TICK_NS = 200_000            # 0.2 ms: current loop (Table 4, Delta T3)
CURRENT_TICKS = 1            # 0.2 ms
SPEED_TICKS = 5              # 1.0 ms (Delta T2)
POSITION_TICKS = 8           # 1.6 ms (Delta T1)
MAIN_TICKS = 80              # 16 ms: main controller setpoint
INTERP_POINTS = MAIN_TICKS // POSITION_TICKS  # ten interpolated points per setpoint
JOINT_STATE_TICKS = 5        # /scara/joint_states, /scara/motor_states, /clock: 1 kHz
DIAGNOSTICS_TICKS = 500      # /diagnostics: 10 Hz of simulated time


def tick_s(tick: int) -> float:
    """Simulated time of ``tick`` in seconds (for display and analysis only)."""
    return tick * TICK_NS * 1e-9


def stamp(tick: int) -> tuple[int, int]:
    """``(sec, nanosec)`` of ``tick`` for a builtin_interfaces/Time."""
    return divmod(tick * TICK_NS, 1_000_000_000)

