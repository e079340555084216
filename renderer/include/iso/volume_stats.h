#pragma once
/// \file volume_stats.h
/// Summaries of a volume's values used for sensible defaults (an isovalue when the user gives none).

#include "iso/volume.h"

namespace iso {

/// Otsu's threshold over a 256-bin histogram of the samples: the isovalue that best separates the two main
/// populations (background and object in most CT and MR scans).
double suggest_isovalue(const Volume& v);

}  // namespace iso

namespace iso {

/// Averages blocks of factor³ samples (the last partial block averages what it has): the paper's 64³ and 128³
/// foot were made this way from the 256³ scan. factor 1 returns a copy.
Volume downsample_average(const Volume& v, int factor);

}  // namespace iso
