"""Port types shared by every stage of the animation pipeline: (name, parent)."""

PORT_TYPES: list[tuple[str, str | None]] = [
    ("skeleton", None),     # nodes.anim.Skeleton
    ("video", None),        # a frame source (video file, image sequence, still)
    ("sync", None),         # frame offsets between synchronised views
    ("camera_rig", None),   # cameras for triangulation (orthogonal / perspective / calibrated)
    ("trace", None),        # Keyed[TraceKey], meta = trace header (skeleton name, views)
    ("segments3d", None),   # Keyed[triangulated 3D segments per link]
    ("poseset", None),      # Keyed[nodes.anim.Pose], meta = Skeleton
    ("clip", None),         # nodes.anim.Clip
    ("timing", None),       # a timing curve (output clock -> motion clock)
    ("path", None),         # a ground path Q(u)
    ("velocity", None),     # travelled distance V(t)
    ("footprints", None),   # footprint list
]
