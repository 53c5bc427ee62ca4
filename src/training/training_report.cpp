// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/training/training_report.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>

#include "visualization/plot.h"
#include "training/training_record.h"

namespace pcl_hfl {
namespace training {

using io::PickleValue;

PickleValue recordToPickle(const EpochRecord& r) {
  auto d = PickleValue::dict();
  auto& m = d.toDict();
  m.set("epoch", r.epoch);
  m.set("lr", r.lr);
  m.set("loss", r.loss);
  m.set("batches", r.batches);
  m.set("clouds", r.clouds);
  m.set("train_seconds", r.train_seconds);
  m.set("clouds_per_second", r.clouds_per_second);
  m.set("train_cpu_seconds", r.train_cpu_seconds);
  m.set("validated", r.validated);
  m.set("ar1", r.validation.ar1);
  m.set("ar5", r.validation.ar5);
  m.set("ar1_percent", r.validation.ar1_percent);
  m.set("mrr", r.validation.mrr);
  m.set("chance_ar1", r.validation.chance_ar1);
  m.set("num_evaluated", static_cast<std::int64_t>(r.validation.num_evaluated));
  m.set("peak_rss_mib", r.peak_rss_mib);
  return d;
}

EpochRecord recordFromPickle(const PickleValue& v) {
  const auto& m = v.toDict();
  auto num = [&](const char* k) {
    const auto* x = m.find(k);
    if (!x) throw FormatError(std::string("training history entry lacks '") + k + "'");
    return x->toDouble();
  };
  EpochRecord r;
  r.epoch = static_cast<int>(num("epoch"));
  r.lr = num("lr");
  r.loss = num("loss");
  r.batches = static_cast<int>(num("batches"));
  r.clouds = static_cast<int>(num("clouds"));
  r.train_seconds = num("train_seconds");
  r.clouds_per_second = num("clouds_per_second");
  if (m.find("train_cpu_seconds")) r.train_cpu_seconds = num("train_cpu_seconds");  // absent in older histories
  r.validated = m.find("validated") && m.find("validated")->toBool();
  r.validation.ar1 = num("ar1");
  r.validation.ar5 = num("ar5");
  r.validation.ar1_percent = num("ar1_percent");
  r.validation.mrr = num("mrr");
  if (m.find("chance_ar1")) r.validation.chance_ar1 = num("chance_ar1");  // absent in older histories
  r.validation.num_evaluated = static_cast<std::size_t>(num("num_evaluated"));
  r.peak_rss_mib = num("peak_rss_mib");
  return r;
}

std::string epochLogCsv(const std::vector<EpochRecord>& records) {
  std::ostringstream out;
  out << "epoch,lr,loss,batches,clouds,train_seconds,clouds_per_second,val_ar1,val_ar5,val_ar1_percent,val_mrr,"
         "val_evaluated,peak_rss_mib,val_chance_ar1,train_cpu_seconds\n";
  char buf[400];
  for (const auto& r : records) {
    if (r.validated)
      std::snprintf(buf, sizeof(buf), "%d,%.6g,%.6f,%d,%d,%.2f,%.3f,%.3f,%.3f,%.3f,%.3f,%zu,%.1f,%.3f,%.2f\n",
                    r.epoch, r.lr, r.loss, r.batches, r.clouds, r.train_seconds, r.clouds_per_second,
                    r.validation.ar1, r.validation.ar5, r.validation.ar1_percent, r.validation.mrr,
                    r.validation.num_evaluated, r.peak_rss_mib, r.validation.chance_ar1, r.train_cpu_seconds);
    else
      std::snprintf(buf, sizeof(buf), "%d,%.6g,%.6f,%d,%d,%.2f,%.3f,,,,,,%.1f,,%.2f\n", r.epoch, r.lr, r.loss,
                    r.batches, r.clouds, r.train_seconds, r.clouds_per_second, r.peak_rss_mib, r.train_cpu_seconds);
    out << buf;
  }
  return out.str();
}

void writeTrainingCurves(const std::string& path, const std::vector<EpochRecord>& records) {
  int last = 1;
  double max_loss = 0.0;
  for (const auto& r : records) {
    last = std::max(last, r.epoch);
    if (std::isfinite(r.loss)) max_loss = std::max(max_loss, r.loss);
  }
  max_loss = max_loss > 0.0 ? max_loss * 1.05 : 1.0;
  visualization::PlotSpec plot;
  plot.title = "TRAINING";
  plot.x = {"EPOCH", 0.0, static_cast<double>(last), visualization::niceTick(0.0, last, 10), 0};
  plot.y = {"LOSS", 0.0, max_loss, max_loss / 5.0, 2};
  plot.y_right = visualization::PlotAxis{"VAL AR@1 (%)", 0.0, 100.0, 20.0, 0};
  visualization::PlotSeries loss{"training loss", visualization::paletteColour(0), {}, false, false};
  visualization::PlotSeries ar1{"validation AR@1", visualization::paletteColour(1), {}, true, true};
  for (const auto& r : records) {
    if (std::isfinite(r.loss)) loss.points.push_back({r.epoch, r.loss});
    if (r.validated && std::isfinite(r.validation.ar1)) ar1.points.push_back({r.epoch, r.validation.ar1});
  }
  plot.series = {loss, ar1};
  io::writeFileAtomically(path, visualization::renderPlot(plot));
}

}  // namespace training
}  // namespace pcl_hfl
