"""Frames of a video file, by PyAV (FFmpeg): every `step`-th frame, at most `max_frames`,
written as PNG files frame_00000.png, ... (numbered by their position in the video)."""
from __future__ import annotations

from pathlib import Path

from tqdm import tqdm

from bench.types import MIN_FRAMES, InputError


def extract_frames(video: Path, folder: Path, step: int, max_frames: int | None,
                   progress: bool | None) -> list[str]:
    """The names of the frames written into `folder` (created), in video order."""
    import av

    folder.mkdir(parents=True)
    names: list[str] = []
    try:
        with av.open(str(video)) as container:
            if not container.streams.video:
                raise InputError(f"{video}: holds no video stream")
            stream = container.streams.video[0]
            bar = tqdm(desc="decode", unit="frame", leave=False,
                       disable=None if progress is None else not progress)
            for k, frame in enumerate(container.decode(stream)):
                if k % step:
                    continue
                name = f"frame_{k:05d}.png"
                frame.to_image().save(folder / name)
                names.append(name)
                bar.update()
                if max_frames is not None and len(names) >= max_frames:
                    break
            bar.close()
    except InputError:
        raise
    except Exception as exc:  # noqa: BLE001 - FFmpeg's errors (av.error.*), and OSError
        raise InputError(f"{video}: cannot be decoded as a video ({type(exc).__name__}: "
                         f"{' '.join(str(exc).split())})") from None
    if len(names) < MIN_FRAMES:
        raise InputError(f"{video}: gives {len(names)} frames with step={step}; at least "
                         f"{MIN_FRAMES} are needed (a longer video or a smaller step)")
    return names
