// SPDX-License-Identifier: BSD-3-Clause
// Checkpoint I/O: the official .pth/.ckpt fixtures, round trips, interoperability with LibTorch's own pickler,
// and the ways a file can be broken or hostile.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <ATen/ATen.h>
#include <caffe2/serialize/inline_container.h>
#include <torch/csrc/jit/serialization/pickle.h>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>

#include "io/torch_archive.h"
#include "training/checkpoint.h"
#include "test_support.h"

using namespace pcl_hfl;
using namespace pcl_hfl::io;
using namespace pcl_hfl::model;

namespace {

// A byte string literal with embedded NULs, without counting its length by hand.
template <size_t N>
std::string raw(const char (&s)[N]) {
  return std::string(s, N - 1);
}

std::string fixtureDir(const std::string& name) { return pcl_hfl_test::sharedDir() + "/fixtures/hotformerloc/" + name; }

using pcl_hfl_test::TempDir;

// A torch-style zip whose data.pkl is `pickle`, plus extra records: lets tests craft hostile or odd pickles.
void writeArchive(const std::string& path, const std::string& pickle,
                  const std::vector<std::pair<std::string, std::string>>& records = {}) {
  caffe2::serialize::PyTorchStreamWriter writer(path);
  writer.writeRecord("data.pkl", pickle.data(), pickle.size());
  for (const auto& r : records) writer.writeRecord(r.first, r.second.data(), r.second.size());
  writer.writeEndOfFile();
}

std::string recordOf(const std::string& path, const std::string& name) {
  caffe2::serialize::PyTorchStreamReader reader(path);
  at::DataPtr ptr;
  size_t size = 0;
  std::tie(ptr, size) = reader.getRecord(name);
  return std::string(static_cast<const char*>(ptr.get()), size);
}

void expectSameStateDict(const StateDict& a, const StateDict& b) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].name, b[i].name) << i;
    EXPECT_EQ(a[i].tensor.scalar_type(), b[i].tensor.scalar_type()) << a[i].name;
    EXPECT_EQ(a[i].tensor.sizes(), b[i].tensor.sizes()) << a[i].name;
    EXPECT_TRUE(a[i].tensor.equal(b[i].tensor)) << a[i].name;
  }
}

const at::Tensor& tensorNamed(const StateDict& sd, const std::string& name) {
  for (const auto& nt : sd)
    if (nt.name == name) return nt.tensor;
  throw std::runtime_error("no tensor " + name);
}

// The numbers of a weights file as test/torch_archive_check.py --numbers reads them: Python's zipfile and pickle,
// the values unpacked with struct, nothing of pcl_hfl's reader.
nlohmann::json independentNumbers(const std::string& path) {
  int rc = -1;
  const std::string out = pcl_hfl_test::runCommand("python3 '" + std::string(PCL_HFL_SOURCE_DIR) +
                                                   "/test/torch_archive_check.py' --numbers '" + path + "' 2>&1",
                                                   &rc);
  EXPECT_EQ(rc, 0) << out;
  return nlohmann::json::parse(out).at("numbers");
}

// Every dtype the writer supports, a 0-d and an empty tensor, a transposed view and two slices of one storage.
StateDict syntheticStateDict() {
  StateDict sd;
  const at::Tensor base = at::arange(24, at::kFloat).reshape({4, 6});
  sd.push_back({"block.0.weight", base.t()});                   // non-contiguous
  sd.push_back({"block.0.bias", base.select(0, 1)});             // offset 6 into the same storage
  sd.push_back({"block.1.rows", base.narrow(0, 2, 2)});          // offset 12, same storage again
  sd.push_back({"norm.num_batches_tracked", at::scalar_tensor(7, at::kLong)});
  sd.push_back({"empty", at::empty({0, 3}, at::kFloat)});
  sd.push_back({"d", at::linspace(-1, 1, 5, at::kDouble)});
  sd.push_back({"h", at::linspace(-2, 2, 5, at::kFloat).to(at::kHalf)});
  sd.push_back({"bf", at::linspace(-3, 3, 5, at::kFloat).to(at::kBFloat16)});
  sd.push_back({"i32", at::arange(-3, 3, at::kInt)});
  sd.push_back({"i16", at::arange(-3, 3, at::kShort)});
  sd.push_back({"i8", at::arange(-3, 3, at::kChar)});
  sd.push_back({"u8", at::arange(250, 256, at::kInt).to(at::kByte)});
  sd.push_back({"mask", at::arange(6, at::kLong).remainder(2).to(at::kBool)});
  return sd;
}

}  // namespace

TEST(Checkpoint, OfficialFixturesLoadWithTheirNumbers) {
  PCL_HFL_REQUIRE_SHARED("fixtures/hotformerloc");
  ASSERT_TRUE(pcl_hfl_test::pythonAvailable()) << "python3 is absent (scripts/install_deps.sh installs it)";
  for (const char* folder : {"tiny-cswp", "tiny-oxford", "tiny-wildplaces"}) {
    SCOPED_TRACE(folder);
    const std::string path = fixtureDir(folder) + "/weights.pth";
    const nlohmann::json e = independentNumbers(path);
    const StateDict pth = loadStateDict(path);
    ASSERT_EQ(pth.size(), e.at("keys").get<std::size_t>());
    EXPECT_EQ(pth.front().name, "backbone.backbone.patch_embed.convs.0.conv.weights");
    EXPECT_EQ(pth[100].name, "backbone.backbone.hotf_stage.hosa_blocks.1.1.norm1.bias");
    EXPECT_EQ(pth.back().name, "pooling.pooling.descriptor_extractor.channel_proj.bias");

    const at::Tensor& first = pth.front().tensor;
    EXPECT_EQ(first.sizes(), (at::IntArrayRef{27, 3, 4}));
    EXPECT_EQ(first.scalar_type(), at::kFloat);
    const at::Tensor flat = first.reshape({-1});
    const auto first_values = e.at("first_values").get<std::vector<float>>();
    ASSERT_EQ(first_values.size(), 4u);
    for (size_t i = 0; i < first_values.size(); ++i) EXPECT_EQ(flat[i].item<float>(), first_values[i]);
    EXPECT_EQ(pth[100].tensor.sizes(), (at::IntArrayRef{32}));
    const auto key100 = e.at("key100_values").get<std::vector<float>>();
    ASSERT_EQ(key100.size(), 3u);
    for (size_t i = 0; i < key100.size(); ++i) EXPECT_EQ(pth[100].tensor[i].item<float>(), key100[i]);
    EXPECT_EQ(pth.back().tensor.sizes().vec(), e.at("last_size").get<std::vector<int64_t>>());
    EXPECT_EQ(pth.back().tensor[0].item<float>(), e.at("last_first_value").get<std::vector<float>>().at(0));

    int64_t numel = 0;
    double sum = 0;
    for (const auto& nt : pth) {
      numel += nt.tensor.numel();
      sum += nt.tensor.to(at::kDouble).sum().item<double>();
    }
    EXPECT_EQ(numel, e.at("numel").get<int64_t>());
    EXPECT_NEAR(sum, e.at("sum").get<double>(), 1e-6);

    // The .ckpt holds the same weights under model_state_dict.
    expectSameStateDict(pth, loadStateDict(fixtureDir(folder) + "/weights.ckpt"));
    expectSameStateDict(pth, loadStateDict(fixtureDir(folder) + "/weights.ckpt", CheckpointEntry::Model));
  }
}

TEST(Checkpoint, OfficialFixtureStructure) {
  PCL_HFL_REQUIRE_SHARED("fixtures/hotformerloc/tiny-cswp");
  const std::string dir = fixtureDir("tiny-cswp");
  // The bare state dict is an OrderedDict whose _metadata holds 280 module prefixes, each {'version': 1}.
  const PickleValue pth = loadTorchArchive(dir + "/weights.pth");
  ASSERT_TRUE(pth.isDict());
  EXPECT_TRUE(pth.toDict().ordered);
  ASSERT_EQ(pth.toDict().attributes.size(), 1u);
  EXPECT_EQ(pth.toDict().attributes[0].first, "_metadata");
  const PickleDict& metadata = pth.toDict().attributes[0].second.toDict();
  EXPECT_EQ(metadata.size(), 280u);
  ASSERT_NE(metadata.find(""), nullptr);
  EXPECT_EQ(metadata.find("")->toDict().find("version")->toInt(), 1);

  const PickleValue ckpt = loadTorchArchive(dir + "/weights.ckpt");
  EXPECT_FALSE(ckpt.toDict().ordered);
  EXPECT_EQ(ckpt.toDict().find("epoch")->toInt(), 7);
  EXPECT_EQ(ckpt.toDict().find("optimizer_state_dict")->toDict().size(), 0u);

  // Asking for an entry the file lacks is a format error naming it.
  EXPECT_THROW(loadStateDict(dir + "/weights.pth", CheckpointEntry::Model), FormatError);
  try {
    loadStateDict(dir + "/weights.ckpt", CheckpointEntry::ModelEma);
    ADD_FAILURE() << "no model_ema_state_dict in the fixture";
  } catch (const FormatError& e) {
    EXPECT_NE(std::string(e.what()).find("model_ema_state_dict"), std::string::npos) << e.what();
  }
}

TEST(Checkpoint, ReadsWhatLibTorchPickleLoadReads) {
  // golden_*.pt are plain dicts, which torch::pickle_load understands: both readers must agree on every tensor.
  PCL_HFL_REQUIRE_SHARED("fixtures/hotformerloc/tiny-cswp/golden_b1.pt");
  const std::string path = fixtureDir("tiny-cswp") + "/golden_b1.pt";
  const std::string bytes = readFile(path);
  const c10::IValue theirs = torch::jit::pickle_load(std::vector<char>(bytes.begin(), bytes.end()));
  const PickleValue ours = loadTorchArchive(path);
  const auto their_dict = theirs.toGenericDict();
  ASSERT_EQ(ours.toDict().size(), their_dict.size());
  size_t i = 0;
  for (const auto& item : their_dict) {
    const auto& mine = ours.toDict().items()[i++];
    ASSERT_EQ(mine.first.toString(), item.key().toStringRef());
    const at::Tensor a = toTensor(mine.second);
    const at::Tensor b = item.value().toTensor();
    EXPECT_EQ(a.scalar_type(), b.scalar_type()) << item.key().toStringRef();
    EXPECT_TRUE(a.equal(b)) << item.key().toStringRef();
  }
}

TEST(Checkpoint, RoundTripKeepsOrderValuesDtypesAndSharing) {
  TempDir tmp;
  const StateDict sd = syntheticStateDict();
  saveStateDict(tmp.file("model.pth"), sd);
  const StateDict back = loadStateDict(tmp.file("model.pth"));
  expectSameStateDict(sd, back);
  // Views keep their layout, and tensors that shared a storage when saved share one when loaded.
  EXPECT_EQ(back[0].tensor.strides(), sd[0].tensor.strides());
  EXPECT_EQ(back[1].tensor.storage_offset(), 6);
  EXPECT_EQ(back[2].tensor.storage_offset(), 12);
  EXPECT_EQ(back[0].tensor.storage().data(), back[1].tensor.storage().data());
  EXPECT_EQ(back[0].tensor.storage().data(), back[2].tensor.storage().data());
  EXPECT_EQ(back[3].tensor.dim(), 0);
  EXPECT_EQ(back[3].tensor.item<int64_t>(), 7);
}

TEST(Checkpoint, AveragedStateDictIsTheMeanOfItsFiles) {
  TempDir tmp;
  const StateDict a = {{"w", at::tensor({1.0f, 2.0f, 3.0f})}, {"b", at::tensor({0.5}, at::kDouble)}};
  const StateDict b = {{"w", at::tensor({3.0f, 4.0f, 9.0f})}, {"b", at::tensor({1.5}, at::kDouble)}};
  const StateDict c = {{"b", at::tensor({4.0}, at::kDouble)}, {"w", at::tensor({2.0f, 0.0f, 0.0f})}};  // other order
  saveStateDict(tmp.file("a.pth"), a);
  saveTrainingCheckpoint(tmp.file("b.ckpt"), 5, b);  // a training checkpoint's model_state_dict counts the same
  saveStateDict(tmp.file("c.pth"), c);
  const StateDict mean = loadAveragedStateDict({tmp.file("a.pth"), tmp.file("b.ckpt"), tmp.file("c.pth")});
  ASSERT_EQ(mean.size(), 2u);
  EXPECT_EQ(mean[0].name, "w");  // the first file's order and dtypes
  EXPECT_EQ(mean[0].tensor.scalar_type(), at::kFloat);
  EXPECT_TRUE(mean[0].tensor.allclose(at::tensor({2.0f, 2.0f, 4.0f})));
  EXPECT_EQ(mean[1].tensor.scalar_type(), at::kDouble);
  EXPECT_DOUBLE_EQ(mean[1].tensor.item<double>(), 2.0);
  expectSameStateDict(loadAveragedStateDict({tmp.file("a.pth")}), a);

  EXPECT_THROW(loadAveragedStateDict({}), InvalidInputError);
  saveStateDict(tmp.file("shape.pth"), {{"w", at::zeros({4})}, {"b", at::zeros({1}, at::kDouble)}});
  saveStateDict(tmp.file("key.pth"), {{"w", at::zeros({3})}, {"bias", at::zeros({1}, at::kDouble)}});
  saveStateDict(tmp.file("fewer.pth"), {{"w", at::zeros({3})}});
  saveStateDict(tmp.file("int.pth"), {{"w", at::zeros({3})}, {"b", at::zeros({1}, at::kLong)}});
  for (const char* bad : {"shape.pth", "key.pth", "fewer.pth", "int.pth"})
    EXPECT_THROW(loadAveragedStateDict({tmp.file("a.pth"), tmp.file(bad)}), ModelError) << bad;
  EXPECT_THROW(loadAveragedStateDict({tmp.file("a.pth"), tmp.file("missing.pth")}), IOError);
}

TEST(Checkpoint, WritesTheOfficialPthLayout) {
  TempDir tmp;
  const std::string path = tmp.file("model.pth");
  saveStateDict(path, syntheticStateDict());

  const std::string archive = readFile(path);
  for (const char* name : {"archive/data.pkl", "archive/data/0", "archive/version", "archive/byteorder"})
    EXPECT_NE(archive.find(name), std::string::npos) << name;
  const std::string pickle = recordOf(path, "data.pkl");
  const std::string head = raw("\x80\x02" "ccollections\nOrderedDict\n");
  EXPECT_EQ(pickle.substr(0, head.size()), head);
  EXPECT_EQ(pickle.back(), '.');

  // _metadata lists every module prefix, parents first, each {'version': 1}.
  const PickleValue top = loadTorchArchive(path);
  ASSERT_EQ(top.toDict().attributes.size(), 1u);
  const PickleDict& metadata = top.toDict().attributes[0].second.toDict();
  std::vector<std::string> prefixes;
  for (const auto& item : metadata.items()) {
    prefixes.push_back(item.first.toString());
    EXPECT_EQ(item.second.toDict().find("version")->toInt(), 1);
  }
  EXPECT_EQ(prefixes, (std::vector<std::string>{"", "block", "block.0", "block.1", "norm"}));
  // Python's zipfile (CRC-32 of every record) and pickle, with torch.load's storage protocol and weights_only globals.
  PCL_HFL_EXPECT_TORCH_LOADABLE(path, "\"keys\": " + std::to_string(syntheticStateDict().size()));
}

TEST(Checkpoint, TorchArchiveCheckAcceptsTheOfficialFixtures) {
  PCL_HFL_REQUIRE_SHARED("fixtures/hotformerloc/tiny-oxford/weights.ckpt");
  PCL_HFL_EXPECT_TORCH_LOADABLE(fixtureDir("tiny-oxford") + "/weights.pth", "\"state_dict\"");
  PCL_HFL_EXPECT_TORCH_LOADABLE(fixtureDir("tiny-oxford") + "/weights.ckpt", "\"epoch\"");
}

TEST(Checkpoint, FixtureRoundTripsThroughOurWriter) {
  PCL_HFL_REQUIRE_SHARED("fixtures/hotformerloc/tiny-oxford/weights.pth");
  TempDir tmp;
  const StateDict sd = loadStateDict(fixtureDir("tiny-oxford") + "/weights.pth");
  saveStateDict(tmp.file("copy.pth"), sd);
  expectSameStateDict(sd, loadStateDict(tmp.file("copy.pth")));
}

TEST(Checkpoint, PlainDictIsReadableByTorchPickleLoad) {
  TempDir tmp;
  PickleValue dict = PickleValue::dict();
  const StateDict sd = syntheticStateDict();
  for (const auto& nt : sd) dict.toDict().set(nt.name, toPickle(nt.tensor));
  saveTorchArchive(tmp.file("plain.pt"), dict);
  const std::string bytes = readFile(tmp.file("plain.pt"));
  const auto theirs = torch::jit::pickle_load(std::vector<char>(bytes.begin(), bytes.end())).toGenericDict();
  ASSERT_EQ(theirs.size(), sd.size());
  for (const auto& nt : sd) EXPECT_TRUE(theirs.at(nt.name).toTensor().equal(nt.tensor)) << nt.name;
}

TEST(Checkpoint, TrainingCheckpointWithEmaAndOptimizerState) {
  TempDir tmp;
  const StateDict model = syntheticStateDict();
  StateDict ema;
  for (const auto& nt : model) ema.push_back({"module." + nt.name, nt.tensor * 2});

  // An Adam-like optimizer state: int keys, nested dicts, tuples, floats, None, bools, a negative and a big int.
  PickleValue optim = PickleValue::dict();
  PickleValue state = PickleValue::dict();
  PickleValue slot = PickleValue::dict();
  slot.toDict().set("step", toPickle(at::scalar_tensor(3.0, at::kFloat)));
  slot.toDict().set("exp_avg", toPickle(at::ones({2, 2})));
  state.toDict().set(0, slot);
  optim.toDict().set("state", state);
  PickleValue group = PickleValue::dict();
  group.toDict().set("lr", 8e-4);
  group.toDict().set("betas", PickleValue::tuple({0.9, 0.999}));
  group.toDict().set("amsgrad", false);
  group.toDict().set("foreach", PickleValue());
  group.toDict().set("params", PickleValue::list({0, 1, 70000, -5, int64_t(1) << 40, -(int64_t(1) << 50)}));
  optim.toDict().set("param_groups", PickleValue::list({group}));

  const std::string path = tmp.file("run_latest.ckpt");
  saveTrainingCheckpoint(path, 42, model,
                         {{"optim_state_dict", optim},
                          {"model_ema_state_dict", stateDictToPickle(ema)},
                          {"wandb_id", "abc123"},
                          {"best_avg_AR_1", 0.5}});

  expectSameStateDict(model, loadStateDict(path));
  expectSameStateDict(model, loadStateDict(path, CheckpointEntry::Model));
  const StateDict ema_back = loadStateDict(path, CheckpointEntry::ModelEma);
  ASSERT_EQ(ema_back.size(), model.size());
  for (size_t i = 0; i < model.size(); ++i) {
    EXPECT_EQ(ema_back[i].name, model[i].name);
    EXPECT_TRUE(ema_back[i].tensor.equal(model[i].tensor * 2)) << model[i].name;
  }

  const PickleValue top = loadTorchArchive(path);
  std::vector<std::string> keys;
  for (const auto& item : top.toDict().items()) keys.push_back(item.first.toString());
  EXPECT_EQ(keys, (std::vector<std::string>{"epoch", "model_state_dict", "optim_state_dict", "model_ema_state_dict",
                                            "wandb_id", "best_avg_AR_1"}));
  EXPECT_EQ(top.toDict().find("epoch")->toInt(), 42);
  EXPECT_EQ(top.toDict().find("wandb_id")->toString(), "abc123");
  EXPECT_EQ(top.toDict().find("best_avg_AR_1")->toDouble(), 0.5);
  const PickleDict& o = top.toDict().find("optim_state_dict")->toDict();
  const PickleDict& s0 = o.find("state")->toDict().find(int64_t(0))->toDict();
  EXPECT_EQ(toTensor(*s0.find("step")).item<float>(), 3.0f);
  EXPECT_TRUE(toTensor(*s0.find("exp_avg")).equal(at::ones({2, 2})));
  const PickleDict& g = o.find("param_groups")->toList().at(0).toDict();
  EXPECT_EQ(g.find("lr")->toDouble(), 8e-4);
  EXPECT_EQ(g.find("betas")->kind(), PickleValue::Kind::Tuple);
  EXPECT_EQ(g.find("betas")->toList().at(1).toDouble(), 0.999);
  EXPECT_FALSE(g.find("amsgrad")->toBool());
  EXPECT_TRUE(g.find("foreach")->isNone());
  std::vector<int64_t> params;
  for (const auto& p : g.find("params")->toList()) params.push_back(p.toInt());
  EXPECT_EQ(params, (std::vector<int64_t>{0, 1, 70000, -5, int64_t(1) << 40, -(int64_t(1) << 50)}));

  EXPECT_THROW(saveTrainingCheckpoint(path, 1, model, {{"epoch", 3}}), InvalidInputError);
}

TEST(Checkpoint, MissingFileIsAnIOError) {
  EXPECT_THROW(loadStateDict("/nonexistent/dir/weights.pth"), IOError);
}

TEST(Checkpoint, TruncatedFilesAreFormatErrors) {
  TempDir tmp;
  saveStateDict(tmp.file("model.pth"), syntheticStateDict());
  const std::string bytes = readFile(tmp.file("model.pth"));
  // Every prefix of the archive is either rejected as a format error or (never) loads.
  for (size_t n = 0; n < bytes.size(); n += 97) {
    writeFileAtomically(tmp.file("cut.pth"), bytes.substr(0, n));
    EXPECT_THROW(loadStateDict(tmp.file("cut.pth")), FormatError) << "prefix of " << n << " bytes";
  }
  // A well-formed archive whose pickle stops early.
  const std::string pickle = recordOf(tmp.file("model.pth"), "data.pkl");
  for (size_t n = 0; n < pickle.size(); n += 13) {
    writeArchive(tmp.file("cutpickle.pth"), pickle.substr(0, n));
    EXPECT_THROW(loadTorchArchive(tmp.file("cutpickle.pth")), FormatError) << "pickle prefix of " << n << " bytes";
  }
}

TEST(Checkpoint, FlippedTensorBytesFailTheCrcCheck) {
  TempDir tmp;
  saveStateDict(tmp.file("model.pth"), syntheticStateDict());
  std::string bytes = readFile(tmp.file("model.pth"));
  // The first float storage holds 0..23; flip a byte of the value 5.0f inside its record.
  const float five = 5.0f;
  const size_t at = bytes.find(std::string(reinterpret_cast<const char*>(&five), 4));
  ASSERT_NE(at, std::string::npos);
  bytes[at + 3] ^= 0x01;
  writeFileAtomically(tmp.file("flipped.pth"), bytes);
  try {
    loadStateDict(tmp.file("flipped.pth"));
    ADD_FAILURE() << "corrupt tensor data accepted";
  } catch (const FormatError& e) {
    EXPECT_NE(std::string(e.what()).find("CRC"), std::string::npos) << e.what();
  }
  // The Python-side check is not blind either.
  ASSERT_TRUE(pcl_hfl_test::pythonAvailable()) << "python3 is absent (scripts/install_deps.sh installs it)";
  int rc = 0;
  const std::string out = pcl_hfl_test::checkTorchArchive(tmp.file("flipped.pth"), &rc);
  EXPECT_NE(rc, 0) << out;
  EXPECT_NE(out.find("CRC"), std::string::npos) << out;
}

TEST(Checkpoint, CorruptPicklesNeverCrash) {
  TempDir tmp;
  saveStateDict(tmp.file("model.pth"), syntheticStateDict());
  const std::string pickle = recordOf(tmp.file("model.pth"), "data.pkl");
  std::vector<std::pair<std::string, std::string>> records;
  for (int k = 0; k < 16; ++k) {
    const std::string name = "data/" + std::to_string(k);
    caffe2::serialize::PyTorchStreamReader reader(tmp.file("model.pth"));
    if (!reader.hasRecord(name)) break;
    records.emplace_back(name, recordOf(tmp.file("model.pth"), name));
  }
  std::mt19937 rng(12345);
  int rejected = 0;
  for (int trial = 0; trial < 300; ++trial) {
    std::string bad = pickle;
    for (int flips = 0; flips < 3; ++flips) bad[rng() % bad.size()] = static_cast<char>(rng() & 0xff);
    writeArchive(tmp.file("bad.pth"), bad, records);
    try {
      loadTorchArchive(tmp.file("bad.pth"));
    } catch (const FormatError&) {
      ++rejected;
    }
  }
  EXPECT_GT(rejected, 0);
}

TEST(Checkpoint, ForbiddenGlobalIsRejectedByName) {
  TempDir tmp;
  // os.system('true') as pickle protocol 2: GLOBAL, one string argument, REDUCE.
  const std::string hostile = raw("\x80\x02" "cos\nsystem\n" "X\x04\x00\x00\x00true" "\x85" "R.");
  writeArchive(tmp.file("evil.pth"), hostile);
  try {
    loadStateDict(tmp.file("evil.pth"));
    ADD_FAILURE() << "hostile pickle accepted";
  } catch (const FormatError& e) {
    EXPECT_NE(std::string(e.what()).find("os.system"), std::string::npos) << e.what();
  }
  // The same through STACK_GLOBAL.
  const std::string stacked = raw("\x80\x04" "\x8c\x02os" "\x8c\x06system" "\x93" ".");
  writeArchive(tmp.file("evil2.pth"), stacked);
  EXPECT_THROW(loadTorchArchive(tmp.file("evil2.pth")), FormatError);
}

TEST(Checkpoint, ForeignAndMalformedContentsAreFormatErrors) {
  TempDir tmp;
  writeFileAtomically(tmp.file("text.pth"), "this is not a checkpoint\n");
  EXPECT_THROW(loadStateDict(tmp.file("text.pth")), FormatError);

  // A valid archive holding a list, and a dict of non-tensors: not state dicts.
  saveTorchArchive(tmp.file("list.pt"), PickleValue::list({1, 2}));
  EXPECT_THROW(loadStateDict(tmp.file("list.pt")), FormatError);
  PickleValue notweights = PickleValue::dict();
  notweights.toDict().set("epoch", 3);
  saveTorchArchive(tmp.file("notweights.pt"), notweights);
  EXPECT_THROW(loadStateDict(tmp.file("notweights.pt")), FormatError);

  // A tensor whose view reaches past its storage, and a storage record of the wrong size.
  const std::string view = raw("\x80\x02" "ctorch._utils\n_rebuild_tensor_v2\n" "((X\x07\x00\x00\x00storage" "ctorch\nFloatStorage\n"
      "X\x01\x00\x00\x00" "0" "X\x03\x00\x00\x00" "cpu" "K\x04" "tQ" "K\x00" "K\x05\x85" "K\x01\x85" "\x89"
      "ccollections\nOrderedDict\n)R" "tR.");
  writeArchive(tmp.file("view.pt"), view, {{"data/0", std::string(16, '\0')}});
  EXPECT_THROW(loadTorchArchive(tmp.file("view.pt")), FormatError);
  writeArchive(tmp.file("short.pt"), view, {{"data/0", std::string(12, '\0')}});
  EXPECT_THROW(loadTorchArchive(tmp.file("short.pt")), FormatError);
  writeArchive(tmp.file("nodata.pt"), view);
  EXPECT_THROW(loadTorchArchive(tmp.file("nodata.pt")), FormatError);

  // An opcode outside the whitelist (INST), and a self-containing list (APPEND of itself through the memo).
  writeArchive(tmp.file("inst.pt"), raw("\x80\x02(ios\nsystem\n."));
  EXPECT_THROW(loadTorchArchive(tmp.file("inst.pt")), FormatError);
  writeArchive(tmp.file("cycle.pt"), raw("\x80\x02]q\x00h\x00" "a."));
  EXPECT_THROW(loadTorchArchive(tmp.file("cycle.pt")), FormatError);
}
