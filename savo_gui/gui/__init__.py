"""gui layer: the SAVO Studio desktop application (Qt via PySide6, 3-D via pyvista/VTK).

A tour, model first (as napari keeps models apart from its Qt views):

* :mod:`.document` - the open document (tissue, angiogram, root, parameters, run directory)
  with signals, and the undoable root and parameter commands. Views observe it and change it
  only through its methods. :mod:`.root_status` (no Qt) words io's verdict on the root for
  the line under the slice views, and whether Start may use it.
* :mod:`.slicing` (no Qt), :mod:`.slice_view`, :mod:`.ortho_view` - three linked orthogonal
  slice views drawing numpy slices as QImages, orientation labels from the affine.
* :mod:`.param_form` - the parameter form built from ``Params`` metadata; :mod:`.run_panel`
  - Start / Pause / Resume / Stop and progress.
* :mod:`.anneal_worker` (no Qt) and :mod:`.controller` - the engine's chunked annealer in a
  superqt generator worker; every worker signal goes to a bound slot of a GUI-thread QObject.
* :mod:`.tree_geometry`, :mod:`.tree_colours` - tube meshes and colour arrays, built in the
  worker, and the territory colours and names; :mod:`.view3d` - the 3-D view that swaps
  them in place, drawn by VTK into a native window (:mod:`.vtk_widget`); :mod:`.plots` -
  live matplotlib plots drawn in their own thread; :mod:`.threads` - thread priorities and
  the gate that keeps helper threads' work out of the 3-D renders.
* :mod:`.inspection` (no Qt), :mod:`.inspect_panel` - morphometry beside BraVa, the paper's
  figures, territory volumes; :mod:`.tree_exports` (no Qt), :mod:`.exports` - the Export
  menu (one export, or all into a folder in a worker), through the same io/analysis
  functions as ``savo export``; :mod:`.povray_render` - POV-Ray rendered in the background,
  with its picture.
* :mod:`.inputs`, :mod:`.session`, :mod:`.runs`, :mod:`.settings` - opening files, run
  directories and sessions; recent files; :mod:`.runs_panel` - the list of runs (read by
  ``io.runlist`` in a worker) to reopen, resume, compare and delete, and the offer to
  resume a stopped run at launch.
* :mod:`.notifier` - every message and question (dialogs, or recorded for tests), and the
  excepthook that logs unexpected errors; :mod:`.main_window`, :mod:`.menus`, :mod:`.app` -
  assembly and the ``savo-gui`` entry point; :mod:`.shortcuts` - Help > Keyboard shortcuts,
  read from the actions and the views' key tables.

The GUI computes nothing of its own: numbers come from core, io and analysis.
"""
