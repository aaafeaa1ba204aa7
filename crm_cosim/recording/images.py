"""Record the image files a plant writes into a directory as ``foxglove.CompressedImage``.

FMI 2.0 has no binary variables, so an FMU that produces pictures (the plate FMU's
vorticity snapshots) writes them as files into a directory named by one of its string
parameters; this observer picks each new file up after the step that wrote it, logs it at
the time encoded in its name, and deletes it.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from crm_cosim.cosim.protocols import Observer
from crm_cosim.recording.recorder import MCAPRecorder

#: ``<anything>_<time>.<format>``: the time (model units) the image shows.
IMAGE_NAME = re.compile(r"_(?P<time>[0-9]+(?:\.[0-9]*)?)\.(?P<format>png|jpe?g|webp)$")


class ImageDirectoryRecorder(Observer):
    """Logs the images plant ``plant`` writes into ``directory`` on ``topic``.

    The images stay available as `images` (``(time, bytes, format)``, in time order)
    for figures of the live run.
    """

    def __init__(self, directory: str | Path, plant: str, topic: str, recorder: MCAPRecorder,
                 frame_id: str = "") -> None:
        self.directory = Path(directory)
        self.plant = plant
        self.topic = topic
        self.recorder = recorder
        self.frame_id = frame_id
        self.images: list[tuple[float, bytes, str]] = []

    def collect(self) -> int:
        """Log and delete every finished image file in the directory; returns how many."""
        try:
            entries = [e for e in os.scandir(self.directory)
                       if not e.name.startswith(".") and e.is_file()]
        except FileNotFoundError:
            return 0
        found = []
        for entry in entries:
            match = IMAGE_NAME.search(entry.name)
            if match is not None:
                found.append((float(match["time"]), entry.path, match["format"]))
        for t, path, image_format in sorted(found):
            data = Path(path).read_bytes()
            image_format = "jpeg" if image_format == "jpg" else image_format
            self.recorder.write_image(self.topic, t, data, image_format, self.frame_id)
            self.images.append((t, data, image_format))
            os.unlink(path)
        return len(found)

    def on_step(self, t: float, plant: str, inputs: np.ndarray, outputs: np.ndarray) -> None:
        if plant == self.plant:
            self.collect()

    def on_end(self, t: float, error: BaseException | None) -> None:
        self.collect()
