"""Export formats: motion out for game engines and DCC tools (docs/export.md).

* ``gltf``: glTF 2.0 (``.glb``, ``.gltf``) with a skin, one animation and a capsule mesh
  (``save_gltf``, ``read_gltf_summary``; pygltflib, imported lazily).
* ``fbx``: FBX written by the installed Blender in the background (``save_fbx``).
* ``formats``: which writer a file name asks for, and the check that reads it back
  (``save_motion``, ``check_written``), shared by the command line and the TUI.

Needs only the core (engine.motion, engine.quat): the layers in pyproject.toml say so.
"""
