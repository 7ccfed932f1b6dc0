"""SLS, split lines: the memory patch re-wired so that the prediction (the R gains feeding x-hat) and
the actuation (the M gains feeding u) each keep their own delay lines and links. Same gains, same
lags, same closed loop as the patch; more memory and more links, and no line is shared between a
predictive IFP and a forward path."""

from dataclasses import replace

from mesocircuit.realizations.patch import SLSPatch, patch_reads, sls_frame


class SplitLines(SLSPatch):
    name = "split-lines"
    title = "SLS split lines (prediction and actuation keep separate histories)"

    def lower(self, b, maps, gains, plant_block):
        frame = sls_frame(b, maps, gains, plant_block)
        for part in (frame.is_r, ~frame.is_r):   # the R reads, then the M reads, each on lines of their own
            patch_reads(b, maps, gains.subset(part),
                        replace(frame, reader=frame.reader[part], lag=frame.lag[part], is_r=frame.is_r[part]))
