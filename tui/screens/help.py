"""The help screen: every binding, by screen. Esc or ? closes it."""

from __future__ import annotations

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import VerticalScroll
from textual.screen import ModalScreen
from textual.widgets import Markdown

HELP = """\
# avatar — keys

Everything works from the keyboard (over SSH too). **ctrl+p** opens the command palette
(convert a file, build the default database, switch screens, save, ...). **Esc** closes
dialogs and this help.

## Screens (anywhere)
| key | screen |
| --- | --- |
| `a` | Archive: clips by category, live |
| `d` | Databases: create, load, save, add clips, settings, statistics |
| `p` | Player |
| `s` | Synthesis: random walks and choice mode |
| `g` | Steering: arrow keys steer the avatar live; lay a path and walk it |
| `?` | this help |
| `q` | quit |

## Archive
`↑ ↓` move, `enter` preview in the player, `v` convert to the maximal skeleton (write a BVH), `b` use as the base of a new database, `i` add to the current database, `h` its skeleton (the joint tree, what maps to what; the Skeleton screen), `o` online (`avatar serve`).

## Databases
`n` new from the selected clips and settings, `e` edit settings (form; Enter rebuilds), `o` load `.avdb`, `w` save, `i` add the archive's selected clip, `b` rebuild, `esc` cancel a build.

## Player and Synthesis
| key | does |
| --- | --- |
| `space` | play / pause |
| `x` | stop (back to the start) |
| `l` | loop on / off |
| `,` `.` | step one frame back / on |
| `[` `]` | slower / faster |
| `home` `end` `pgup` `pgdn` | scrub (or click the timeline) |
| `← →` `↑ ↓` | orbit / tilt the camera |
| `+` `-` | zoom |
| `shift+arrows` | pan |
| mouse | drag over the picture to orbit, the wheel to zoom, shift-drag or right-drag to pan |
| `c` | camera tracking on / off |
| `r` | reset the camera |
| `h` | the skeleton of what plays (Player) |
| `F2`–`F9` | ask for the database's labels (the row of keys on screen; with a database) |

## Skeleton
The clip's joint tree: each joint's canonical name (or *unmapped*), channels and offset; the maximal-skeleton joints the clip lacks; the converter's warnings. `↑ ↓` select a joint (it lights up on the avatar), `enter` fold / unfold, `e` expand all, `esc` back.

## Steering
`← →` turn left / right, `↑ ↓` faster / slower, `space` stop, `r` reset. `m` path mode: arrows move the cursor on the top-down map, `enter` (or a mouse click) drops a point, `backspace` undoes one, `c` clears, `f` walks the path, `esc` back to steering; `+` `-` zoom the map.

## Synthesis
`n` new random walk (seed shown; `e` to set it), `m` choice mode on / off, `1`–`9` take that upcoming transition, `t` a script ("walk 4, run 3, jump": checked as you type, Enter plays it), `w` save the motion as BVH, glTF (`.glb`, `.gltf`) or FBX (`.fbx`, through Blender) (then: a rig to write it onto, or empty for the maximal skeleton).
"""


class HelpScreen(ModalScreen[None]):
    DEFAULT_CSS = """
    HelpScreen { align: center middle; }
    HelpScreen > VerticalScroll { width: 90%; height: 90%; border: thick $accent; background: $surface; }
    """
    BINDINGS = [Binding("escape,question_mark,q", "dismiss", "Close")]

    def compose(self) -> ComposeResult:
        with VerticalScroll():
            yield Markdown(HELP)
