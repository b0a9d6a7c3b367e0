"""glTF documents the tests write: a 10 x 10 floor quad at y = 0 (mesh 0, an embedded buffer)
with the nodes, lights and other top-level parts a test needs."""
import base64

import numpy as np

FLOOR_POSITIONS = np.array([[-5, 0, -5], [5, 0, -5], [5, 0, 5], [-5, 0, 5]], np.float32)
FLOOR_INDICES = np.array([0, 2, 1, 0, 3, 2], np.uint16)


def floor_document(nodes, lights=None, **extra) -> dict:
    """The document: `nodes` (a test names node 0 {"mesh": 0} itself), every node in scene 0;
    KHR_lights_punctual with `lights` unless None; `extra` top-level keys (cameras, ...)."""
    blob = FLOOR_POSITIONS.tobytes() + FLOOR_INDICES.tobytes()
    doc = {
        "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": list(range(len(nodes)))}],
        "nodes": list(nodes),
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
        "buffers": [{"byteLength": len(blob),
                     "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode()}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": FLOOR_POSITIONS.nbytes},
                        {"buffer": 0, "byteOffset": FLOOR_POSITIONS.nbytes, "byteLength": FLOOR_INDICES.nbytes}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
                       "min": [-5, 0, -5], "max": [5, 0, 5]},
                      {"bufferView": 1, "componentType": 5123, "count": 6, "type": "SCALAR"}],
        **extra,
    }
    if lights is not None:
        doc["extensionsUsed"] = ["KHR_lights_punctual"]
        doc["extensions"] = {"KHR_lights_punctual": {"lights": lights}}
    return doc
