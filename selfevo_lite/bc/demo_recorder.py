"""Chapter 2 — record your own demonstrations: drive the env with a keyboard, joystick or G29 wheel.

``python -m selfevo_lite record-demos`` (:func:`cli_record_demos`) opens a pygame window, turns the
input into the env action [accel, steer] (:class:`InputMapping`, :class:`InputState`) and writes the
log in the :mod:`selfevo_lite.bc.demos` format, the same as the shipped expert log, so
``python -m selfevo_lite train-bc --demos <out>`` trains the basic model on your driving.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass

import gymnasium as gym
import numpy as np

from selfevo_lite import manifest, paths
from selfevo_lite.bc.demos import FORMAT_VERSION, DemoLog, EpisodeBuffer, save_demos
from selfevo_lite.config import ArgumentParser, check, finite, non_negative_int, output_file, positive_int
from selfevo_lite.kinematics import DT_S
import selfevo_lite.sim.env  # noqa: F401  (registers the env)

@dataclass
class InputMapping:
    """How pygame input becomes the env action [accel, steer] ∈ [-1, 1]² (recorder).

    Keyboard: ↑/W throttle, ↓/S brake, ←/A and →/D steer (rate-limited towards ±``key_steer``),
    R restarts the episode, Esc/Q ends the recording (the log is saved).

    Joystick / wheel (a Logitech G29 appears as one pygame joystick). Defaults follow the G29 on Linux:
    axis 0 steering (−1 full left … +1 full right), axis 2 throttle, axis 3 brake, pedals reporting
    ``pedal_released`` (+1) when up and ``pedal_pressed`` (−1) when fully down. Other devices: change the
    axes (``--steer-axis`` …), set ``throttle_axis == brake_axis`` for a single centred throttle/brake
    stick (up = negative = throttle), or invert with ``invert_steer``.

    | field | meaning |
    |---|---|
    | device | ``"keyboard"`` or ``"joystick"`` |
    | joystick_index | which pygame joystick |
    | steer_axis, throttle_axis, brake_axis | axis numbers |
    | invert_steer | flip the steering sign |
    | steer_gain | steer = gain · axis (clipped) — <1 makes a wheel less twitchy |
    | pedal_released, pedal_pressed | raw axis values of a pedal up / fully down |
    | deadzone | |axis| below this is 0 (steering) / pedal travel below this is 0 |
    | key_steer | keyboard steering magnitude while a key is held, in [0, 1] |
    | key_steer_rate_per_s | how fast keyboard steering ramps, per second |
    """

    device: str = "keyboard"
    joystick_index: int = 0
    steer_axis: int = 0
    throttle_axis: int = 2
    brake_axis: int = 3
    invert_steer: bool = False
    steer_gain: float = 1.0
    pedal_released: float = 1.0
    pedal_pressed: float = -1.0
    deadzone: float = 0.02
    key_steer: float = 0.15
    key_steer_rate_per_s: float = 1.0

    def __post_init__(self) -> None:
        n = type(self).__name__
        check(self.device in ("keyboard", "joystick"), n, "device", self.device, "'keyboard' or 'joystick'")
        for f in ("joystick_index", "steer_axis", "throttle_axis", "brake_axis"):
            v = getattr(self, f)
            check(isinstance(v, int) and v >= 0, n, f, v, "an integer >= 0")
        check(finite(self.pedal_released) and finite(self.pedal_pressed) and self.pedal_released != self.pedal_pressed,
              n, "pedal_pressed", self.pedal_pressed, "a number different from pedal_released")
        for f in ("steer_gain", "key_steer_rate_per_s"):
            check(finite(getattr(self, f)) and getattr(self, f) > 0, n, f, getattr(self, f), "a positive number")
        check(finite(self.deadzone) and 0 <= self.deadzone < 0.5, n, "deadzone", self.deadzone, "a number in [0, 0.5)")
        check(finite(self.key_steer) and 0 < self.key_steer <= 1, n, "key_steer", self.key_steer, "a number in (0, 1]")


class InputState:
    """Turns a stream of pygame events into [accel, steer] (tracks held keys and last axis values).

    Built from events only (never polls the device), so injected events drive it exactly like real ones.
    """

    def __init__(self, mapping: InputMapping) -> None:
        self.m = mapping
        self.keys: set[str] = set()
        self.axes: dict[int, float] = {}
        self.key_steer = 0.0
        self.quit = False
        self.restart = False

    def handle(self, event) -> None:
        import pygame  # optional dependency, only needed to record

        if event.type == pygame.QUIT:
            self.quit = True
        elif event.type in (pygame.KEYDOWN, pygame.KEYUP):
            name = {pygame.K_UP: "up", pygame.K_w: "up", pygame.K_DOWN: "down", pygame.K_s: "down",
                    pygame.K_LEFT: "left", pygame.K_a: "left", pygame.K_RIGHT: "right", pygame.K_d: "right"
                    }.get(event.key)
            if event.type == pygame.KEYDOWN:
                if event.key in (pygame.K_ESCAPE, pygame.K_q):
                    self.quit = True
                elif event.key == pygame.K_r:
                    self.restart = True
                elif name:
                    self.keys.add(name)
            elif name:
                self.keys.discard(name)
        elif event.type == pygame.JOYAXISMOTION:
            self.axes[int(event.axis)] = float(event.value)

    def _pedal(self, axis: int) -> float:
        """Pedal travel in [0, 1] (0 until the axis has reported: SDL shows pedals at 0 before first use)."""
        if axis not in self.axes:
            return 0.0
        m = self.m
        travel = (self.axes[axis] - m.pedal_released) / (m.pedal_pressed - m.pedal_released)
        travel = min(1.0, max(0.0, travel))
        return 0.0 if travel < m.deadzone else travel

    def action(self, dt_s: float = DT_S) -> np.ndarray:
        """The command [accel, steer] ∈ [-1, 1]² for the next step."""
        m = self.m
        if m.device == "keyboard":
            accel = (1.0 if "up" in self.keys else 0.0) - (1.0 if "down" in self.keys else 0.0)
            target = m.key_steer * ((1.0 if "right" in self.keys else 0.0) - (1.0 if "left" in self.keys else 0.0))
            step = m.key_steer_rate_per_s * dt_s
            self.key_steer += float(np.clip(target - self.key_steer, -step, step))
            steer = self.key_steer
        else:
            raw = self.axes.get(m.steer_axis, 0.0)
            raw = 0.0 if abs(raw) < m.deadzone else raw
            steer = (-1.0 if m.invert_steer else 1.0) * m.steer_gain * raw
            if m.throttle_axis == m.brake_axis:  # one centred stick: up (negative) = throttle
                v = self.axes.get(m.throttle_axis, 0.0)
                accel = 0.0 if abs(v) < m.deadzone else -v
            else:
                accel = self._pedal(m.throttle_axis) - self._pedal(m.brake_axis)
        return np.clip(np.array([accel, steer], dtype=np.float32), -1.0, 1.0)


def record_human(env_config: dict | None = None, mapping: InputMapping | None = None, seed: int = 0,
                 n_episodes: int = 3, realtime: bool = True, max_steps: int | None = None,
                 keep_crashes: bool = False, event_hook=None, window: tuple[int, int] = (900, 260),
                 command: str = "") -> DemoLog:
    """Drive the env yourself in a pygame window and return the log (episode i uses seed + i).

    ``event_hook(frame)`` (tests) is called before each frame's event poll (frame 0, 1, … counts loop
    iterations, including the one that handles a restart), e.g. to ``pygame.event.post`` scripted events.
    ``max_steps`` caps the steps of the whole recording (all episodes together). Episodes that end in a
    collision or off the road are dropped unless ``keep_crashes`` (their outcome is in the meta either way).
    """
    import pygame  # optional dependency, only needed to record

    mapping = mapping or InputMapping()
    for sub in (pygame.display, pygame.font):
        sub.init()
    joystick = None
    if mapping.device == "joystick":
        pygame.joystick.init()
        if pygame.joystick.get_count() > mapping.joystick_index:
            joystick = pygame.joystick.Joystick(mapping.joystick_index)
        elif event_hook is None:
            raise ValueError(f"InputMapping.joystick_index = {mapping.joystick_index}: only "
                             f"{pygame.joystick.get_count()} joystick(s) connected")
    screen = pygame.display.set_mode(window)
    pygame.display.set_caption("selfevo-lite: record demonstrations (Esc/Q to finish, R to restart)")
    font = pygame.font.Font(None, 22)
    clock = pygame.time.Clock()
    env = gym.make("selfevo_lite/MixedTraffic-v0", config=dict(env_config or {}), render_mode="rgb_array")
    inp = InputState(mapping)
    logs, episodes_meta, step, frame = [], [], 0, 0
    try:
        for i in range(n_episodes):
            obs, info = env.reset(seed=seed + i)
            buf, outcome, ret = EpisodeBuffer(), "quit", 0.0
            while True:
                if event_hook is not None:
                    event_hook(frame)
                frame += 1
                for ev in pygame.event.get():
                    inp.handle(ev)
                if inp.quit or (max_steps is not None and step >= max_steps):
                    outcome = "quit"
                    break
                if inp.restart:
                    inp.restart, outcome = False, "restarted"
                    break
                scene = env.unwrapped.scene()
                a = inp.action()
                buf.add(obs, scene, scene.time_s, a)
                obs, r, term, trunc, info = env.step(a)
                ret += r
                step += 1
                _draw(screen, font, env, info, a, i, n_episodes)
                if realtime:
                    clock.tick(1.0 / DT_S)
                if term or trunc:
                    outcome = ("off_road" if info["off_road"] else "collision" if info["crashed"]
                               else "arrived" if info["arrived"] else "time_limit")
                    break
            keep = len(buf) > 0 and (keep_crashes or outcome not in ("collision", "off_road"))
            episodes_meta.append({"seed": seed + i, "outcome": outcome, "records": len(buf), "kept": bool(keep),
                                  "return": float(ret), "collided_with": info.get("collided_with")})
            if keep:
                logs.append(buf.to_log(len(logs)))
            if inp.quit or (max_steps is not None and step >= max_steps):
                break
    finally:
        env.close()
        pygame.display.quit()
    meta = {"producer": "human (record-demos)", "command": command, "seed": seed, "env_config": env_config or {},
            "input_mapping": asdict(mapping), "joystick_name": joystick.get_name() if joystick else None,
            "episodes": episodes_meta, "collisions_kept": sum(1 for e in episodes_meta if e["kept"] and e["outcome"] in ("collision", "off_road")),
            "format_version": FORMAT_VERSION, "dt_s": DT_S}
    return DemoLog.concatenate(logs, meta=meta)


def _draw(screen, font, env, info, action, ep, n_ep) -> None:
    import pygame  # optional dependency, only needed to record

    frame = env.render()
    if frame is not None:
        surf = pygame.surfarray.make_surface(np.ascontiguousarray(np.asarray(frame).swapaxes(0, 1)))
        screen.blit(pygame.transform.smoothscale(surf, (screen.get_width(), screen.get_height() - 60)), (0, 0))
    else:
        screen.fill((40, 40, 40))
    pygame.draw.rect(screen, (20, 20, 20), (0, screen.get_height() - 60, screen.get_width(), 60))
    txt = (f"episode {ep + 1}/{n_ep}   t {info['time_s']:5.1f} s   speed {info['speed']:5.1f} m/s   "
           f"accel {action[0]:+.2f}  steer {action[1]:+.2f}")
    screen.blit(font.render(txt, True, (230, 230, 230)), (10, screen.get_height() - 45))
    pygame.display.flip()


# ---------------------------------------------------------------------------------------------- CLI
def cli_record_demos(argv: list[str]) -> int:
    """Drive the env yourself (keyboard, joystick or Logitech G29 wheel) and record demonstrations."""
    p = ArgumentParser(prog="python -m selfevo_lite record-demos", description=cli_record_demos.__doc__,
                       epilog="Keyboard: arrows or WASD, R restarts the episode, Esc/Q finishes and saves. "
                              "Then train on your log: python -m selfevo_lite train-bc --demos <out>")
    p.add_argument("--device", choices=("keyboard", "joystick"), default="keyboard")
    p.add_argument("--joystick-index", type=non_negative_int, default=0)
    p.add_argument("--steer-axis", type=int, default=InputMapping.steer_axis)
    p.add_argument("--throttle-axis", type=int, default=InputMapping.throttle_axis)
    p.add_argument("--brake-axis", type=int, default=InputMapping.brake_axis,
                   help="equal to --throttle-axis for one centred throttle/brake stick")
    p.add_argument("--invert-steer", action="store_true")
    p.add_argument("--steer-gain", type=float, default=InputMapping.steer_gain)
    p.add_argument("--pedal-released", type=float, default=InputMapping.pedal_released)
    p.add_argument("--pedal-pressed", type=float, default=InputMapping.pedal_pressed)
    p.add_argument("--episodes", type=positive_int, default=3)
    p.add_argument("--seed", type=non_negative_int, default=1000, help="episode i uses env seed seed + i")
    p.add_argument("--out", type=output_file, default=None, help="output .npz (default runs_local/human_demos_<time>.npz)")
    p.add_argument("--keep-crashes", action="store_true", help="keep episodes that end in a collision")
    p.add_argument("--no-realtime", action="store_true", help="do not pace at 10 Hz")
    p.add_argument("--max-steps", type=positive_int, default=None)
    p.add_argument("--list-joysticks", action="store_true", help="print the connected joysticks and their axes")
    p.add_argument("--force", action="store_true", help=manifest.FORCE_HELP)
    a = p.parse_args(argv)
    if a.out is not None:
        manifest.refuse_unforced(a.out, a.force, "--out", f"e.g. --out runs_local/{a.out.name}")
    if a.list_joysticks:
        import pygame  # optional dependency, only needed to record

        pygame.joystick.init()
        for i in range(pygame.joystick.get_count()):
            j = pygame.joystick.Joystick(i)
            print(f"{i}: {j.get_name()}  axes={j.get_numaxes()} buttons={j.get_numbuttons()}")
        print(f"{pygame.joystick.get_count()} joystick(s)")
        return 0
    mapping = InputMapping(device=a.device, joystick_index=a.joystick_index, steer_axis=a.steer_axis,
                           throttle_axis=a.throttle_axis, brake_axis=a.brake_axis, invert_steer=a.invert_steer,
                           steer_gain=a.steer_gain, pedal_released=a.pedal_released, pedal_pressed=a.pedal_pressed)
    out = a.out or paths.ROOT / "runs_local" / f"human_demos_{time.strftime('%Y%m%d_%H%M%S')}.npz"
    cmd = " ".join(["python -m selfevo_lite record-demos"] + list(argv))
    log = record_human(mapping=mapping, seed=a.seed, n_episodes=a.episodes, realtime=not a.no_realtime,
                       max_steps=a.max_steps, keep_crashes=a.keep_crashes, command=cmd)
    save_demos(log, out)
    print(json.dumps({"out": str(out), "episodes": log.n_episodes, "records": len(log),
                      "outcomes": [e["outcome"] for e in log.meta["episodes"]]}, indent=1))
    return 0
