"""Pairing of the bridge with one publisher of the damper kinematics (issue 14 item 2).

Defence in depth behind DDS Security: the bench moves only on commands from *one* writer of
``/panto/damper/kinematics`` -- the one configured (``pairing.writer_id``, its DDS GUID as 32 hex
digits, as ``/panto/bench/status`` key ``pairing.writer`` shows it) or else the first writer
whose sample arrives while it is the only one matched.  A sample from any other writer is
dropped and counted; any second writer matched on the topic (whether it has sent anything or
not) is a latched fault (``rogue_kinematics_writer``: SAFE_STOP).

Where the middleware cannot name the writer of a sample (rclpy up to Jazzy passes no publisher
gid with a message: :attr:`~panto_ros.middleware.base.MessageInfo.publisher_id` is ``''``) a
sample is accepted only while the paired writer is the only one matched, so a second writer
stops the bench as soon as discovery reports it; samples that arrive before that cannot be told
apart.  After a normal end of the run (sim_node's status DONE) the bridge unpairs once the
writer has left (:meth:`WriterPairing.release`), so the next run's simulator pairs again.
Without security, a writer that *replaces* the paired one otherwise (the simulator crashed, a
rogue with another GUID in its place) is refused; one that forges the paired GUID is not --
that is what DDS Security's authentication is for.
"""
from __future__ import annotations

from typing import Sequence


class WriterPairing:
    """Decide, per sample, whether its writer is the paired one.

    Parameters
    ----------
    writer_id : str
        The writer to pair with; ``''`` = the first one (see the module docstring).
    """

    def __init__(self, writer_id: str = '') -> None:
        self.configured = writer_id.strip().lower()
        self.paired: str | None = self.configured or None
        self.accepted = 0
        self.rejected = 0
        self.rogue: list[str] = []
        self.fault = ''

    def _rogue(self, writer: str, why: str) -> None:
        if writer and writer not in self.rogue:
            self.rogue.append(writer)
        if not self.fault:
            self.fault = why

    def accept(self, writer: str, matched: Sequence[str] | None) -> bool:
        """Is a sample from ``writer`` ('' = unknown) to be used? ``matched``: current writers.

        Latches :attr:`fault` (text) when it sees a second writer.
        """
        matched = list(matched) if matched is not None else None
        if self.paired is None:
            candidates = [writer] if writer else (matched if matched and len(matched) == 1
                                                  else [])
            if len(candidates) == 1 and (matched is None or len(matched) <= 1):
                self.paired = candidates[0]
            else:
                self.rejected += 1
                self._rogue(writer, f'{len(matched or [])} kinematics writers matched before '
                            f'pairing: {matched}')
                return False
        if writer:
            ok = writer == self.paired
        else:
            ok = matched is not None and matched == [self.paired]
        if ok:
            self.accepted += 1
            return True
        self.rejected += 1
        self._rogue(writer, f'sample from kinematics writer {writer or "(unknown)"}, paired with '
                    f'{self.paired}')
        return False

    def check_graph(self, matched: Sequence[str] | None) -> None:
        """Latch :attr:`fault` if a writer other than the paired one is matched."""
        if matched is None:
            return
        others = [w for w in matched if w != self.paired]
        if self.paired is None:
            others = list(matched) if len(matched) > 1 else []
        for w in others:
            self._rogue(w, f'second kinematics writer {w} matched (paired with {self.paired})')

    def release(self, matched: Sequence[str] | None) -> bool:
        """After a *normal* end of the run: unpair once the paired writer has left.

        The next run's writer is then paired by the same rule as the first.  Not after a loss
        (a crash): a writer that replaces a vanished simulator stays refused.  Returns whether
        it unpaired.
        """
        if (matched is None or self.fault or self.paired is None or self.paired in matched
                or self.paired == self.configured):
            return False
        self.paired = None
        return True

    def status(self) -> dict[str, object]:
        """Keys ``pairing.writer``, ``pairing.accepted``, ``pairing.rejected``, ``pairing.rogue``."""
        return {'pairing.writer': self.paired or '', 'pairing.accepted': self.accepted,
                'pairing.rejected': self.rejected, 'pairing.rogue': ','.join(self.rogue)}
