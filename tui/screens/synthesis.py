"""Synthesis screen: random walks through the database (the seed shown and settable)
and choice mode after Lee et al. 2002: the top-k upcoming transitions, each with its
probability and a small top-down preview of its root path, taken with keys 1-9.
Action requests: F2-F9 ask for the database's labels (the row of keys under the state),
planned by engine.control.actions from the frame on screen. `w` saves the generated motion as
BVH, glTF or FBX (docs/export.md)."""

from __future__ import annotations

import random
from pathlib import Path
from typing import TYPE_CHECKING

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.screen import Screen
from textual.widget import Widget
from textual.widgets import Header, Static

from engine.export.formats import SAVE_SUFFIXES, WRITABLE
from engine.text import printable

from .. import graph
from ..messages import DatabaseReady, FrameShown, Progress
from ..widgets import action_keys
from ..widgets.action_keys import action_keys_text
from ..widgets.footer import KeysFooter
from ..widgets.minimap import RootMiniMap
from ..widgets.player_view import PlayerView
from .dialogs import AskDialog

if TYPE_CHECKING:
    from engine.graph.database import Database

TOP_K = 4
WALK_SECONDS = 20.0
LOOKAHEAD_SECONDS = 1.0  # choice mode extends the walk when less than this is left


def middle_cut(name: str, width: int) -> str:
    """`name` in `width` cells, cut in the middle with … when longer: clip names of one archive
    share their start (walk_navigate_turns_…) and differ at the end (…_09_12), so both show."""
    if width < 1 or len(name) <= width:
        return name
    if width < 5:
        return name[: width - 1] + "…"
    tail = (width - 1) // 2
    return name[: width - 1 - tail] + "…" + name[len(name) - tail :]


def _int_or_error(v: str) -> str:
    try:
        int(v)
        return ""
    except ValueError:
        return "a whole number"


class ChoiceRow(Horizontal):
    def __init__(self, index: int, **kwargs) -> None:
        super().__init__(classes="choice", **kwargs)
        self.index = index

    def compose(self) -> ComposeResult:
        yield RootMiniMap()
        yield Static("", markup=False)

    def _room(self) -> int:
        """Cells for the text beside the preview (the side panel's width less the preview's and
        the padding; known before this row is first laid out)."""
        side = self.parent.content_size.width if isinstance(self.parent, Widget) else 0
        preview = self.query_one(RootMiniMap).styles.width
        return side - int(preview.value if preview is not None else 0) - 2

    def show(
        self, choice: graph.Choice | None, past=None, share: int = 0, fps: float = 30.0, passed: bool = False
    ) -> None:
        """A choice as its key takes it: `share` its chance among those listed (%). A choice
        the walk has `passed` stays in its place, marked, until the list is new."""
        self.display = choice is not None
        if choice is None:
            return
        self.query_one(RootMiniMap).set_path(choice.root_path, past)
        # one fact a line, cut with … when narrow (CSS: no wrapping): a clip name is never wrapped mid-word
        t = Text()
        t.append(f"{self.index + 1}", style="dim reverse" if passed else "bold reverse")
        if passed:
            t.append(" passed\n", style="dim")
            t.append(middle_cut(printable(choice.clip), self._room()), style="dim strike")
        else:
            t.append(f" {share}%", style="bold")
            t.append(f"  in {choice.frames_ahead / fps:.1f} s\n")
            t.append(middle_cut(printable(choice.clip), self._room()), style="cyan")
            t.append(f"\nfrom frame {choice.frame}")
            if choice.leads_to:  # what it leads to (Lee's higher layer): a label and where the root goes
                t.append(f" · {printable(choice.leads_to)}", style="green")
        self.query_one(Static).update(t)


class SynthesisScreen(Screen):
    BINDINGS = [
        Binding("n", "randomize", "Random walk"),
        Binding("e", "seed", "Seed"),
        Binding("m", "choice_mode", "Choice mode"),
        Binding("w", "save", "Save"),
        Binding("t", "script", "Script", show=False),
        *[Binding(str(i), f"pick({i - 1})", f"Take {i}", show=False) for i in range(1, 10)],
        *action_keys.BINDINGS,
    ]

    def __init__(self, view_args: dict, **kwargs) -> None:
        super().__init__(**kwargs)
        self.view_args = view_args
        self.seed = 1
        self.choice_mode = False
        self.live: graph.LiveWalk | None = None
        self.choices: list[graph.Choice] = []  # the choices on screen, as each stands now (key i + 1 takes choices[i])
        self.open: list[bool] = []  # which of them the walk has not passed yet
        self.shares: list[int] = []  # their chances among themselves, % (summing to 100)
        self.item = None
        self.transitions: list[str] = []

    def compose(self) -> ComposeResult:
        yield Header()
        with Horizontal():
            yield PlayerView(id="synth-view", **self.view_args)
            with Vertical(id="synth-side"):
                yield Static(id="synth-state", markup=False)
                yield Static(id="synth-actions", markup=False)
                for i in range(TOP_K):
                    yield ChoiceRow(i, id=f"choice-{i}")
                yield Static(id="synth-log", markup=False)
        yield KeysFooter()

    def on_mount(self) -> None:
        self.sub_title = "Synthesis"
        self.show_choices()
        self.show_state()
        self.query_one(PlayerView).focus()
        if self.database is not None:
            self.action_randomize(self.seed)

    @property
    def view(self) -> PlayerView:
        return self.query_one(PlayerView)

    @property
    def database(self) -> Database | None:
        return self.app.session.database  # type: ignore[attr-defined]  # Screen.app is App[Any]

    def show_state(self, note: str = "") -> None:
        t = Text()
        t.append(f"seed {self.seed}", style="bold")
        t.append(f"   {'choice mode' if self.choice_mode else 'random walk'}\n")
        if self.choice_mode:
            t.append("% chance among the choices shown\n", style="dim")
        if self.database is None:
            problem = graph.available()
            t.append(printable(problem) if problem else "no database yet (building the default…)", style="yellow")
            t.append("\n")
        if note:
            t.append(printable(note) + "\n")
        t.append("n walk · e seed · m choices · t script · w save", style="dim")
        self.query_one("#synth-state", Static).update(t)
        self.query_one("#synth-actions", Static).update(action_keys_text(self.action_labels()))

    def action_labels(self) -> tuple[str, ...]:
        db = self.database
        return graph.label_names(db)[:8] if db is not None else ()

    def action_request(self, index: int) -> None:
        """Ask for the index-th label: planned from the frame on screen, played, then the walk goes on."""
        names = self.action_labels()
        db = self.database
        if db is None or index >= len(names) or self.item is None or self.view.playback is None:
            return
        from engine.control.actions import Unreachable

        shown = int(self.view.playback.frame)
        try:
            if not self.choice_mode or self.live is None:
                started = graph.request_from(db, self.seed, self.item, shown, names[index])
                if started is None:
                    return
                self.live, plan = started
                self.choice_mode = True
                self.requested_at = 0
                self._play(self.live.item())
                if self.view.playback is not None:
                    self.view.playback.loop = False
            else:
                plan = self.live.request(names[index], self.live.start + shown)
                self.requested_at = shown + self.live.start
                self._play_live()
        except Unreachable as exc:
            self.show_state(f"{names[index]}: {exc}")
            return
        self.transitions.append(f"asked for {printable(plan.label)}")
        self._log()
        self._refresh_choices()
        self.show_state(f"{plan.label} in {plan.seconds:.1f} s")

    def show_choices(self) -> None:
        past = None
        if self.live is not None:
            past = self.live.root_path_so_far()
        fps = self.database.settings.fps if self.database is not None else 30.0
        for i in range(TOP_K):
            if i < len(self.choices):
                self.query_one(f"#choice-{i}", ChoiceRow).show(
                    self.choices[i], past, self.shares[i], fps, passed=not self.open[i]
                )
            else:
                self.query_one(f"#choice-{i}", ChoiceRow).show(None)

    def _log(self) -> None:
        self.query_one("#synth-log", Static).update(
            Text("\n".join(self.transitions[-8:]), no_wrap=True, overflow="ellipsis")
        )

    # ---- random walks ------------------------------------------------------------
    def action_randomize(self, seed: int | None = None) -> None:
        if self.database is None:
            self.show_state("no database to walk through yet")
            return
        if seed is None:
            self.seed = random.randrange(1, 100000)
        self.choice_mode = False
        self.live = None
        self.choices, self.open, self.shares = [], [], []
        self.show_choices()
        self.show_state("walking…")
        self.run_worker(lambda: self._walk(self.database, self.seed), thread=True, exclusive=True, group="walk")

    def _walk(self, db, seed: int) -> None:
        try:
            item = graph.random_walk(db, seed, WALK_SECONDS)
        except Exception as exc:
            self.app.call_from_thread(self.show_state, f"{type(exc).__name__}: {exc}")
            return
        self.app.call_from_thread(self._play, item)

    def _play(self, item, keep: bool = False) -> None:
        self.item = item
        if not keep:
            self.transitions = []
        self.view.set_item(item, keep_position=keep)
        self.show_state()

    def action_seed(self) -> None:
        def done(v: str | None) -> None:
            if v:
                self.seed = int(v)
                if self.choice_mode:
                    self.start_live()
                else:
                    self.action_randomize(self.seed)

        self.app.push_screen(AskDialog("Seed for the random walk:", str(self.seed), validate=_int_or_error), done)

    # ---- scripts (engine.synthesis.script, as `avatar synth --script`) ------------------
    def action_script(self) -> None:
        """A script ("walk 4, run 3, jump"), checked as it is typed against the database's labels, played."""
        db = self.database
        if db is None:
            self.show_state("no database yet")
            return

        def check(text: str) -> str:
            return graph.check_script(db, text) if text else "write LABEL SECONDS items, e.g. walk 4, run 3, jump"

        def done(text: str | None) -> None:
            if text:
                self.script = text
                self.choice_mode, self.live, self.choices = False, None, []
                self.show_choices()
                self.show_state("solving the script…")
                self.run_worker(lambda: self._solve(db, text), thread=True, exclusive=True, group="walk")

        labels = ", ".join(printable(n) for n in graph.label_names(db)) or "none"
        self.app.push_screen(
            AskDialog(
                f"Script (labels: {labels}):",
                getattr(self, "script", ""),
                hint="LABEL SECONDS, ... (a bare label: one occurrence) · Enter plays it, Esc cancels",
                validate=check,
                as_you_type=True,
            ),
            done,
        )

    def _solve(self, db, text: str) -> None:
        try:
            item = graph.script_item(db, text, self.seed)
        except Exception as exc:  # an AvatarError says what to change; anything else is shown, not raised
            self.app.call_from_thread(self.show_state, f"script: {exc}")
            return
        self.app.call_from_thread(self._play, item)
        self.app.call_from_thread(self.show_state, f"script: {text}")

    # ---- choice mode -----------------------------------------------------------------
    def action_choice_mode(self) -> None:
        if self.choice_mode:
            self.choice_mode = False
            self.live = None
            self.choices, self.open, self.shares = [], [], []
            self.show_choices()
            self.show_state()
            return
        self.start_live()

    def start_live(self) -> None:
        if self.database is None:
            self.show_state("no database yet")
            return
        try:
            self.live = graph.LiveWalk(self.database, self.seed)
        except Exception as exc:
            self.show_state(f"{type(exc).__name__}: {exc}")
            return
        self.choice_mode = True
        self._play(self.live.item())
        if self.view.playback is not None:
            self.view.playback.loop = False  # the walk grows instead
        self._refresh_choices()

    def _refresh_choices(self) -> None:
        """A new list: the top choices, the most probable first (keys 1-9 take them in that
        order), each with its chance among them. It stays on screen until one is taken or the
        walk has passed them all (`_age_choices`): what a key takes is what is shown."""
        choices = self.live.choices(TOP_K) if self.live is not None else []
        self.choices = sorted(choices, key=lambda c: (-c.probability, c.frames_ahead))
        self.open = [True] * len(self.choices)
        self.shares = graph.shares([c.probability for c in self.choices])
        self.show_choices()

    def _age_choices(self) -> None:
        """The walk grew: each choice shown counts down, or is marked passed in its place;
        once all have passed, a new list."""
        assert self.live is not None  # in choice mode
        for i, c in enumerate(self.choices):
            now = self.live.still_open(c) if self.open[i] else None
            if now is None:
                self.open[i] = False
            else:
                self.choices[i] = now
        if any(self.open):
            self.show_choices()
        else:
            self._refresh_choices()

    def action_pick(self, index: int) -> None:
        if not self.choice_mode or self.live is None or index >= len(self.choices):
            return
        c = self.live.still_open(self.choices[index]) if self.open[index] else None
        if c is None:
            self.open[index] = False
            self.show_choices()
            self.app.notify(f"The walk has passed choice {index + 1}; take another.", timeout=2)
            return
        self.live.take(c)
        self.transitions.append(f"took {index + 1}: {printable(c.clip)}:{c.frame} ({self.shares[index]}%)")
        self._log()
        self._play_live()
        self._refresh_choices()

    def _play_live(self) -> None:
        assert self.live is not None  # in choice mode
        dropped = self.live.trim()
        if dropped and self.view.playback is not None:
            self.view.playback.frame = max(0.0, self.view.playback.frame - dropped)
        self._play(self.live.item(), keep=True)

    def on_frame_shown(self, message: FrameShown) -> None:
        message.stop()
        if not self.choice_mode or self.live is None or self.item is None:
            return
        left = self.item.motion.num_frames - 1 - message.frame
        if left < LOOKAHEAD_SECONDS * self.item.motion.fps:
            ahead = [c for c, o in zip(self.choices, self.open, strict=True) if o]
            c = self.live.take_default(max(ahead, key=lambda c: c.frames_ahead) if ahead else None)
            if c is not None:
                self.transitions.append(f"auto: {printable(c.clip)}:{c.frame} ({c.probability:.0%})")
                self._log()
            self._play_live()
            self._age_choices()

    # ---- saving -----------------------------------------------------------------------
    def action_save(self) -> None:
        if self.item is None:
            self.show_state("nothing generated yet")
            return
        item = self.live.item(whole=True) if self.choice_mode and self.live is not None else self.item

        def save(path: str, rig: str | None) -> None:
            if rig is None:  # Esc on the rig question: nothing is written
                return
            from engine.export.formats import kind_of

            if rig:
                self.rig_path = rig
            if Path(path).parent == synth_folder:
                synth_folder.mkdir(parents=True, exist_ok=True)
            where = f" on the rig {rig}" if rig else ""
            try:  # feet cleaned on the maximal skeleton; _write puts it onto the rig
                motion = graph.clean_feet(self.database, item)
            except Exception as exc:
                self.show_state(f"cannot save: {exc}")
                return
            if kind_of(path) != "fbx":
                self._write(motion, path, rig, where)
                return
            self.show_state(f"writing {path} through Blender...")  # seconds: off the event loop
            self.run_worker(lambda: self._write(motion, path, rig, where, thread=True), thread=True, group="save")

        def done(path: str | None) -> None:
            if path:
                self.app.push_screen(
                    AskDialog(
                        "Onto a rig? A BVH of your character (names, rest pose, units); empty: the maximal skeleton",
                        getattr(self, "rig_path", ""),
                        validate=lambda v: (
                            "" if not v or (v.endswith(".bvh") and Path(v).is_file()) else "no BVH file there"
                        ),
                    ),
                    lambda rig: save(path, rig),
                )

        from engine.archive import synth_dir

        # by default with the archive, where `avatar serve` lists and plays it (docs/archive.md)
        synth_folder = synth_dir(self.app.archive_root)
        default = str(synth_folder / f"synth_seed{self.seed}.bvh")
        self.app.push_screen(
            AskDialog(
                "Save the generated motion as .bvh, .glb or .gltf (glTF 2.0), or .fbx (through Blender):",
                default,
                validate=lambda v: "" if v.lower().endswith(SAVE_SUFFIXES) else "the name must end in " + WRITABLE,
            ),
            done,
        )

    def _write(self, motion, path: str, rig: str, where: str, thread: bool = False) -> None:
        """Write the motion (onto `rig` when given) in the format `path` names (engine.export.formats);
        say what happened. thread: called from a worker thread (FBX runs Blender for seconds)."""
        import engine
        from engine.export.formats import save_motion

        say = self.app.call_from_thread if thread else (lambda f, *a, **k: f(*a, **k))
        try:
            if rig:
                from engine.retarget.rig import onto

                motion, report = onto(motion, engine.load_bvh(rig))
                save_motion(motion, path, name=Path(path).stem, rig=report.rig)
            else:
                save_motion(motion, path, name=Path(path).stem)
        except Exception as exc:
            say(self.show_state, f"cannot save: {exc}")
            return
        say(self.show_state, f"saved {path}{where}")
        say(self.app.notify, printable(f"wrote {path}{where}"), title="Saved")

    # ---- the session -------------------------------------------------------------------
    def on_database_ready(self, message: DatabaseReady) -> None:
        self.show_state()
        if self.item is None and self.database is not None:
            self.action_randomize(self.seed)

    def on_progress(self, message: Progress) -> None:
        if not message.done:
            self.show_state(f"{message.job}: {message.text} {message.fraction:.0%}")
