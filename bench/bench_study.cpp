// Study throughput: runs/s of the parallel runner with 1 and 2 threads and the speed-up, on a
// shipped study (results go to a sink that keeps nothing, so this measures simulation + checks).
//
//   build/bench_study [STUDY.toml] [SAMPLES]     (default studies/example2_uncertain.toml, 2000)

#include <cstdio>
#include <cstdlib>
#include <string>

#include "io/study_file.hpp"
#include "study/runner.hpp"

using namespace trackbound;

namespace {
class NullSink : public StudySink {
 public:
  void Write(std::span<const SampleResult> batch) override { rows += batch.size(); }
  std::size_t rows = 0;
};
}  // namespace

int main(int argc, char** argv) {
  const std::string path = argc > 1 ? argv[1] : TRACKBOUND_SOURCE_DIR "/studies/example2_uncertain.toml";
  StudySpec spec = io::LoadStudyFile(path);
  if (argc > 2) spec.samples = std::strtoull(argv[2], nullptr, 10);
  else spec.samples = std::min<std::uint64_t>(spec.samples, 2000);
  std::printf("study %s, %llu samples, horizon %g s, %s rtol %g\n", spec.name.c_str(),
              static_cast<unsigned long long>(spec.samples), spec.simulation.horizon,
              ToString(spec.simulation.integrator.method).c_str(), spec.simulation.integrator.rtol);
  double rate1 = 0.0;
  for (int threads : {1, 2}) {
    NullSink sink;
    RunnerOptions o;
    o.threads = threads;
    const StudyOutcome out = RunStudy(spec, o, sink);
    const double rate = static_cast<double>(out.done) / out.wall_s;
    if (threads == 1) rate1 = rate;
    std::printf("threads %d: %.2f s, %.1f runs/s, %.3f ms per run%s\n", threads, out.wall_s, rate,
                1e3 * out.wall_s * threads / static_cast<double>(out.done),
                threads == 1 ? "" : (", speed-up " + std::to_string(rate / rate1)).c_str());
  }
  return 0;
}
