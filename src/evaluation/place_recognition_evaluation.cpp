#include <pcl_hfl/evaluation/place_recognition_evaluation.h>

#include <algorithm>
#include <limits>
#include <cmath>
#include <cstdio>
#include <map>
#include <ostream>
#include <sstream>
#include <unordered_map>
#include <unordered_set>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>
#include <pcl_hfl/evaluation/ranking.h>

#include "evaluation/plot.h"
#include "retrieval/exact_search.h"

namespace pcl_hfl {
namespace evaluation {

namespace {

using retrieval::PositionRecord;

struct Group {
  std::string run;
  std::vector<std::size_t> rows;  // rows of the full database or query set
};

// Groups rows by a key, in order of first appearance.
std::vector<Group> groupBy(const std::vector<std::size_t>& rows, const std::vector<const PositionRecord*>& meta,
                           bool by_run) {
  std::vector<Group> groups;
  std::unordered_map<std::string, std::size_t> slot;
  for (std::size_t r : rows) {
    const std::string key = by_run ? meta[r]->run : std::string("*");
    auto it = slot.find(key);
    if (it == slot.end()) {
      it = slot.emplace(key, groups.size()).first;
      groups.push_back({key, {}});
    }
    groups[it->second].rows.push_back(r);
  }
  return groups;
}

std::vector<const PositionRecord*> lookup(const io::DescriptorSet& set,
                                          const std::unordered_map<std::string, const PositionRecord*>& by_name,
                                          const char* role) {
  std::vector<const PositionRecord*> out(set.size());
  for (std::size_t i = 0; i < set.size(); ++i) {
    const auto it = by_name.find(set.names[i]);
    if (it == by_name.end())
      throw InvalidInputError(std::string(role) + " descriptor '" + set.names[i] + "' has no position in the metadata");
    out[i] = it->second;
  }
  return out;
}

RecallMetrics evaluatePair(const io::DescriptorSet& database, const std::vector<const PositionRecord*>& db_meta,
                           const Group& db, const io::DescriptorSet& queries,
                           const std::vector<const PositionRecord*>& q_meta, const Group& qs,
                           const EvaluationOptions& opt, std::vector<QueryOutcome>& outcomes) {
  std::vector<float> rows;
  rows.reserve(db.rows.size() * database.descriptor_size);
  for (std::size_t r : db.rows) rows.insert(rows.end(), database.row(r), database.row(r) + database.descriptor_size);

  const double r2 = opt.threshold * opt.threshold;
  std::vector<std::vector<std::size_t>> truth(qs.rows.size()), excluded(qs.rows.size());
  std::size_t max_excluded = 0;
  for (std::size_t qi = 0; qi < qs.rows.size(); ++qi) {
    const PositionRecord& q = *q_meta[qs.rows[qi]];
    for (std::size_t j = 0; j < db.rows.size(); ++j) {
      const PositionRecord& d = *db_meta[db.rows[j]];
      const bool same_run = d.run == q.run;
      const bool exclude = same_run && ((opt.pooled && opt.skip_same_run) ||
                                        (opt.exclude_time_window > 0 && std::isfinite(q.time) &&
                                         std::isfinite(d.time) && std::fabs(q.time - d.time) < opt.exclude_time_window));
      if (exclude) {
        excluded[qi].push_back(j);
        continue;
      }
      const double dx = d.position.x - q.position.x, dy = d.position.y - q.position.y;
      if (dx * dx + dy * dy <= r2) truth[qi].push_back(j);
    }
    max_excluded = std::max(max_excluded, excluded[qi].size());
  }
  std::vector<float> qdata;
  qdata.reserve(qs.rows.size() * queries.descriptor_size);
  for (std::size_t r : qs.rows) qdata.insert(qdata.end(), queries.row(r), queries.row(r) + queries.descriptor_size);
  std::vector<std::unordered_set<std::size_t>> skip(qs.rows.size());
  for (std::size_t qi = 0; qi < qs.rows.size(); ++qi) skip[qi].insert(excluded[qi].begin(), excluded[qi].end());
  const auto retrieved = rankExact(
      rows.data(), db.rows.size(), qdata.data(), qs.rows.size(), database.descriptor_size, kNumNeighbours,
      [&skip](std::size_t q, std::size_t row) { return skip[q].count(row) > 0; }, max_excluded);
  for (std::size_t qi = 0; qi < qs.rows.size(); ++qi) {
    QueryOutcome o;
    o.query = qs.rows[qi];
    o.evaluated = !truth[qi].empty();
    if (!retrieved[qi].empty()) {
      const std::size_t best = retrieved[qi][0];
      o.top_match = db.rows[best];
      o.distance = std::sqrt(retrieval::detail::squaredDistance(queries.row(qs.rows[qi]), database.row(db.rows[best]),
                                                                database.descriptor_size));
      o.correct = std::find(truth[qi].begin(), truth[qi].end(), best) != truth[qi].end();
    }
    outcomes.push_back(o);
  }
  return computeRecall(retrieved, truth, db.rows.size());
}

std::string fmt(double v, int decimals = 2) {
  if (std::isnan(v)) return "nan";
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.*f", decimals, v);
  return buf;
}

}  // namespace

EvaluationReport evaluatePlaceRecognition(const io::DescriptorSet& database, const io::DescriptorSet& queries,
                                          const std::vector<PositionRecord>& metadata,
                                          const EvaluationOptions& opt) {
  database.validate();
  queries.validate();
  std::string reason;
  if (!isCompatible(database, queries, &reason)) throw InvalidInputError("database vs queries: " + reason);
  if (!(opt.threshold > 0)) throw InvalidInputError("true-positive threshold must be positive");
  std::unordered_map<std::string, const PositionRecord*> by_name;
  for (const auto& r : metadata) by_name.emplace(r.name, &r);
  const auto db_meta = lookup(database, by_name, "database");
  const auto q_meta = lookup(queries, by_name, "query");
  const std::unordered_set<std::string> db_runs(opt.database_runs.begin(), opt.database_runs.end());
  // Settings that need metadata columns: refused when the columns are not there, instead of silently ignored.
  if (opt.exclude_time_window > 0)
    for (const auto* meta : {&db_meta, &q_meta})
      for (const PositionRecord* r : *meta)
        if (!std::isfinite(r->time))
          throw InvalidInputError("the time window exclusion needs a 'time' for every descriptor ('" + r->name +
                                  "' has none): add a time column to the metadata or drop --exclude-time");

  std::vector<std::string> locations;
  std::map<std::string, std::pair<std::vector<std::size_t>, std::vector<std::size_t>>> rows;
  auto note = [&](const std::string& loc) {
    if (!rows.count(loc)) locations.push_back(loc);
    return &rows[loc];
  };
  for (std::size_t i = 0; i < database.size(); ++i)
    if (db_runs.empty() || db_runs.count(db_meta[i]->run)) note(db_meta[i]->location)->first.push_back(i);
  for (std::size_t i = 0; i < queries.size(); ++i) note(q_meta[i]->location)->second.push_back(i);

  EvaluationReport report;
  for (const auto& loc : locations) {
    const auto db_groups = groupBy(rows[loc].first, db_meta, !opt.pooled);
    const auto q_groups = groupBy(rows[loc].second, q_meta, !opt.pooled);
    std::vector<RecallMetrics> pair_metrics;
    for (const auto& db : db_groups)
      for (const auto& qs : q_groups) {
        if (!opt.pooled && opt.skip_same_run && db.run == qs.run) continue;
        PairResult pr{loc, db.run, qs.run, evaluatePair(database, db_meta, db, queries, q_meta, qs, opt, report.outcomes)};
        pair_metrics.push_back(pr.metrics);
        report.pairs.push_back(std::move(pr));
      }
    if (!pair_metrics.empty()) report.locations.push_back({loc, meanMetrics(pair_metrics)});
  }
  if (report.pairs.empty()) {
    bool one_run = true;
    for (const auto* meta : {&db_meta, &q_meta})
      for (const PositionRecord* r : *meta) one_run = one_run && r->run == db_meta.front()->run;
    throw InvalidInputError(
        one_run && !opt.pooled && opt.skip_same_run
            ? std::string("every descriptor belongs to one run") +
                  (db_meta.front()->run.empty() ? " (the metadata has no 'run' column)" : "") +
                  ", so every (database run, query run) pair is skipped as same-run: give runs, --keep-same-run, "
                  "or --pooled (with --exclude-time for temporal exclusion)"
            : "no (database run, query run) pair to evaluate (check --database-runs and the metadata's runs)");
  }
  std::vector<RecallMetrics> loc_metrics;
  for (const auto& l : report.locations) loc_metrics.push_back(l.metrics);
  report.average = meanMetrics(loc_metrics);
  return report;
}

void printReport(std::ostream& out, const EvaluationReport& report) {
  char line[256];
  const char* head = "%-8s %-16s %-10s %-10s %8s %9s %7s %7s %7s %7s %7s %7s\n";
  std::snprintf(line, sizeof(line), head, "level", "location", "db_run", "query_run", "queries", "evaluated", "AR@1",
                "AR@5", "AR@10", "AR@25", "AR@1%", "MRR");
  out << line;
  auto row = [&](const char* level, const std::string& loc, const std::string& dbr, const std::string& qr,
                 const RecallMetrics& m) {
    std::snprintf(line, sizeof(line), "%-8s %-16s %-10s %-10s %8zu %9zu %7s %7s %7s %7s %7s %7s\n", level,
                  loc.empty() ? "-" : loc.c_str(), dbr.empty() ? "-" : dbr.c_str(), qr.empty() ? "-" : qr.c_str(),
                  m.num_queries, m.num_evaluated, fmt(m.recall_at_n[0]).c_str(), fmt(m.recall_at_n[4]).c_str(),
                  fmt(m.recall_at_n[9]).c_str(), fmt(m.recall_at_n[24]).c_str(), fmt(m.recall_at_one_percent).c_str(),
                  fmt(m.mrr).c_str());
    out << line;
  };
  for (const auto& p : report.pairs) row("pair", p.location, p.database_run, p.query_run, p.metrics);
  for (const auto& l : report.locations) row("location", l.location, "", "", l.metrics);
  row("average", "", "", "", report.average);
}

void writeReportCsv(const std::string& path, const EvaluationReport& report) {
  std::ostringstream out;
  out << "level,location,database_run,query_run,num_queries,num_evaluated";
  for (int n = 1; n <= kNumNeighbours; ++n) out << ",ar@" << n;
  out << ",ar@1%,mrr\n";
  auto row = [&](const char* level, const std::string& loc, const std::string& dbr, const std::string& qr,
                 const RecallMetrics& m) {
    out << level << ',' << loc << ',' << dbr << ',' << qr << ',' << m.num_queries << ',' << m.num_evaluated;
    for (double v : m.recall_at_n) out << ',' << fmt(v, 6);
    out << ',' << fmt(m.recall_at_one_percent, 6) << ',' << fmt(m.mrr, 6) << '\n';
  };
  for (const auto& p : report.pairs) row("pair", p.location, p.database_run, p.query_run, p.metrics);
  for (const auto& l : report.locations) row("location", l.location, "", "", l.metrics);
  row("average", "", "", "", report.average);
  io::writeFileAtomically(path, out.str());
}

std::vector<PrecisionRecallPoint> precisionRecall(const EvaluationReport& report) {
  std::vector<const QueryOutcome*> ranked;
  std::size_t evaluated = 0;
  for (const auto& o : report.outcomes) {
    evaluated += o.evaluated;
    if (o.top_match != SIZE_MAX) ranked.push_back(&o);
  }
  std::sort(ranked.begin(), ranked.end(), [](const QueryOutcome* a, const QueryOutcome* b) {
    return a->distance < b->distance;
  });
  std::vector<PrecisionRecallPoint> out;
  std::size_t accepted = 0, correct = 0;
  for (std::size_t i = 0; i < ranked.size(); ++i) {
    ++accepted;
    correct += ranked[i]->correct;
    if (i + 1 < ranked.size() && ranked[i + 1]->distance == ranked[i]->distance) continue;  // one point per threshold
    out.push_back({ranked[i]->distance, 100.0 * correct / accepted,
                   evaluated ? 100.0 * correct / evaluated : std::numeric_limits<double>::quiet_NaN()});
  }
  return out;
}

void writePrecisionRecallPlot(const std::string& path, const EvaluationReport& report, const std::string& title) {
  const auto pr = precisionRecall(report);
  detail::PlotSpec plot;
  plot.title = title.empty() ? "PRECISION-RECALL OVER THE MATCH DISTANCE" : title;
  plot.x = {"RECALL (% OF EVALUATED QUERIES)", 0.0, 100.0, 10.0, 0};
  plot.y = {"PRECISION (%)", 0.0, 100.0, 10.0, 0};
  detail::PlotSeries curve{"top-1 match accepted below a distance", detail::paletteColour(0), {}, false, false};
  const PrecisionRecallPoint* best = nullptr;
  double best_f1 = -1.0;
  for (const auto& p : pr) {
    curve.points.push_back({p.recall, p.precision});
    const double f1 = p.precision + p.recall > 0 ? 2.0 * p.precision * p.recall / (p.precision + p.recall) : 0.0;
    if (std::isfinite(f1) && f1 > best_f1) {
      best_f1 = f1;
      best = &p;
    }
  }
  plot.series.push_back(curve);
  if (best) {
    char label[96];
    std::snprintf(label, sizeof(label), "best F1 at distance %.3f", best->threshold);
    plot.series.push_back({label, detail::paletteColour(1), {{best->recall, best->precision}}, true, false});
  }
  io::writeFileAtomically(path, detail::renderPlot(plot));
}

void writeRecallPlot(const std::string& path, const EvaluationReport& report, const std::string& title) {
  detail::PlotSpec plot;
  plot.title = title.empty() ? "RECALL@N" : title;
  plot.x = {"N (CANDIDATES RETRIEVED)", 1.0, static_cast<double>(kNumNeighbours), 4.0, 0};
  plot.y = {"AR@N (%)", 0.0, 100.0, 10.0, 0};
  std::vector<std::pair<std::string, const RecallMetrics*>> curves;
  for (const auto& l : report.locations) curves.push_back({l.location.empty() ? "all" : l.location, &l.metrics});
  if (report.locations.size() > 1) curves.push_back({"average", &report.average});
  for (std::size_t c = 0; c < curves.size(); ++c) {
    detail::PlotSeries series;
    series.label = curves[c].first;
    series.colour = detail::paletteColour(c);
    for (int n = 1; n <= kNumNeighbours; ++n) series.points.push_back({n, curves[c].second->recall_at_n[n - 1]});
    plot.series.push_back(std::move(series));
  }
  io::writeFileAtomically(path, detail::renderPlot(plot));
}

}  // namespace evaluation
}  // namespace pcl_hfl
