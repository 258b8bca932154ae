// The composition protocol (FlowMDM's; the paper's Table 2): every test
// sequence of (caption, length) segments (data.sequences/<split>.json) is generated as
// ONE stream (src/stream), then
//  * subsequences — each generated segment against the real segments: FID, R-precision
//    (batches of eval.batch_size, or all segments when fewer), MM-Dist, Diversity;
//  * transitions — windows of eval.transition_window frames centred on each boundary
//    (windows that do not fit in the motion are left out, and counted): FID and
//    Diversity against the real windows, Peak Jerk and Area Under Jerk, the AUJ measured
//    against the mean jerk of the real windows (reported as gt_mean_jerk);
// repeated eval.composition_repeats times, mean ± 1.96·σ/√R.
#pragma once
#include "eval/evaluator.h"
#include "eval/t2m_protocol.h"
#include "src/pipeline/text_to_motion.h"

namespace ms::eval {

ProtocolReport evaluate_composition(const config::Config& config, pipeline::TextToMotion& generator,
                                    TextMotionEvaluator& evaluator, const data::MotionDataset& captions_source,
                                    const std::string& split);

}  // namespace ms::eval
