#include "fogcal/sim/plan_prediction.hpp"

#include "fogcal/sim/in_process_bench.hpp"

namespace fogcal::sim {

calib::FullFitResult predict_plan(const calib::Plan& plan, const PredictionBench& bench) {
  WorldOptions w;
  w.seed = 1;  // the coefficients and the stand's directions at which the Jacobian is taken
  w.noise = NoisePreset::None;
  w.stand_axes = bench.stand_axes;
  w.latitude = bench.site.latitude;
  w.height = bench.site.height;
  w.tilt = bench.tilt;
  w.positioning_error = 0.0;
  WorldConfig config = random_world(w);
  config.site.surveyed_gravity = bench.site.surveyed_gravity;
  config.probe.sample_rate = plan.sample_rate;
  config.stand.dynamics = bench.dynamics;
  World world(config);
  const calib::Observations obs = run_plan(world, plan);
  calib::FullFitOptions o;
  o.noise = bench.noise;
  o.exclude_flagged = false;  // noiseless: nothing to flag; every point counts
  return calib::fit_full(obs, o);
}

}  // namespace fogcal::sim
