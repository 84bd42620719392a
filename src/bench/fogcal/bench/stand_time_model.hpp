#pragma once
// The stand-time model of a bench (docs/plan-design.md §Stand time): calib's pure arithmetic
// (fogcal/calib/stand_time.hpp) with the bench file's stand and the sequencer's own waits.

#include "fogcal/bench/bench_file.hpp"
#include "fogcal/bench/run_store.hpp"
#include "fogcal/bench/sequencer.hpp"
#include "fogcal/calib/plan.hpp"
#include "fogcal/calib/stand_time.hpp"

namespace fogcal::bench {

/// Each axis's move profile ([turntable.AXIS] rate_deg_per_s, accel_deg_per_s2), the stand's
/// settle ([turntable] settle_s), the operator's time per hand flip ([turntable] flip_s, a
/// single-axis table only), half of poll_ms as the latency of seeing the stand in position, and
/// the sequencer's orientation check and turn slack (`sequencer`), at the plan's sample rate.
/// On a time-scaled simulator ([simulator] time_scale) the poll's wall-time latency is that many
/// times longer in probe time. Throws InputError naming the bench file and the key the model needs
/// and does not find.
calib::StandTimeModel stand_time_model(const BenchFile& bench, const calib::Plan& plan,
                                       const SequencerOptions& sequencer = {});

/// The stand time a run took, s of probe time: from the first frame of its first step's first
/// attempt to the last frame of its last completed step (what predict_stand_time predicts; for a
/// run without retries, holds or resumes). Throws StoreError for a run with no completed step.
double measured_stand_time(const RunStore& store, std::int64_t run);

}  // namespace fogcal::bench
