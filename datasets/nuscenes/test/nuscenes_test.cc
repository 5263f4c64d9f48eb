#include "datasets/nuscenes/nuscenes.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "base/file.h"
#include "base/status_matchers.h"
#include "datasets/nuscenes/table_writer.h"
#include "datasets/nuscenes/test/small_dataset.h"
#include "gtest/gtest.h"

namespace bevel::nuscenes {
namespace {

using ::bevel::testing::StatusIs;
using ::testing::AllOf;
using ::testing::HasSubstr;
using testing::kVersion;
using testing::SmallDataset;

class NuScenesTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const ::testing::TestInfo* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = absl::StrCat(std::getenv("TEST_TMPDIR"), "/", info->name());
    car_ = data_.AddCar({110, 201, 0.8}, {8, 1});
    data_.AddCar({80, 190, 0.8}, {0, 0}, {0, 1, 2}, "vehicle.truck");
    data_.Write(dir_);
  }
  std::string TablePath(const std::string& table) const {
    return absl::StrCat(dir_, "/", kVersion, "/", table, ".json");
  }
  // Replaces the first `from` in a table's file with `to`.
  void Corrupt(const std::string& table, const std::string& from, const std::string& to) {
    std::string text = *ReadFileToString(TablePath(table));
    const size_t at = text.find(from);
    ASSERT_NE(at, std::string::npos) << from << " not in " << table;
    text.replace(at, from.size(), to);
    ASSERT_OK(WriteFileAtomically(TablePath(table), text));
  }
  absl::StatusOr<std::unique_ptr<NuScenes>> Load(int threads = 2) {
    LoadOptions options;
    options.num_threads = threads;
    return NuScenes::Load(dir_, kVersion, options);
  }

  SmallDataset data_;
  int32_t car_ = 0;
  std::string dir_;
};

TEST_F(NuScenesTest, LoadsEveryTableWithItsRecords) {
  ASSERT_OK_AND_ASSIGN(auto nusc, Load());
  const Tables& written = data_.builder.tables();
  EXPECT_EQ(nusc->categories().size(), written.category.size());
  EXPECT_EQ(nusc->attributes().size(), 8u);
  EXPECT_EQ(nusc->visibilities().size(), 4u);
  EXPECT_EQ(nusc->sensors().size(), 7u);
  EXPECT_EQ(nusc->scenes().size(), 1u);
  EXPECT_EQ(nusc->samples().size(), 6u);
  // 6 keyframes + 5 sweeps of lidar, 6 x 6 camera images.
  EXPECT_EQ(nusc->sample_data().size(), 11u + 36u);
  EXPECT_EQ(nusc->ego_poses().size(), nusc->sample_data().size());
  EXPECT_EQ(nusc->sample_annotations().size(), 9u);
  EXPECT_EQ(nusc->maps().size(), 1u);
  // Values survive exactly, numbers included.
  for (size_t i = 0; i < written.ego_pose.size(); ++i) {
    EXPECT_EQ(nusc->ego_poses()[i].translation, written.ego_pose[i].translation);
    EXPECT_EQ(nusc->ego_poses()[i].rotation, written.ego_pose[i].rotation);
    EXPECT_EQ(nusc->ego_poses()[i].timestamp_us, written.ego_pose[i].timestamp_us);
  }
  for (size_t i = 0; i < written.calibrated_sensor.size(); ++i) {
    EXPECT_EQ(nusc->calibrated_sensors()[i].camera_intrinsic,
              written.calibrated_sensor[i].camera_intrinsic);
    EXPECT_EQ(nusc->calibrated_sensors()[i].has_camera_intrinsic,
              written.calibrated_sensor[i].has_camera_intrinsic);
  }
  EXPECT_EQ(nusc->sample_data()[3].filename, written.sample_data[3].filename);
  EXPECT_EQ(nusc->visibilities()[3].token.ToString(), "4");
}

TEST_F(NuScenesTest, OneThreadAndTwoThreadsAgree) {
  ASSERT_OK_AND_ASSIGN(auto one, Load(1));
  ASSERT_OK_AND_ASSIGN(auto two, Load(2));
  for (const char* table : {"sample_data", "sample_annotation", "ego_pose", "instance"}) {
    EXPECT_EQ(*TableJson(one->tables(), table), *TableJson(two->tables(), table)) << table;
  }
}

TEST_F(NuScenesTest, WrittenTablesReadBackIdentically) {
  ASSERT_OK_AND_ASSIGN(auto nusc, Load());
  for (const char* table :
       {"category", "attribute", "visibility", "instance", "sensor", "calibrated_sensor",
        "ego_pose", "log", "scene", "sample", "sample_data", "sample_annotation", "map"}) {
    EXPECT_EQ(*TableJson(nusc->tables(), table), *ReadFileToString(TablePath(table))) << table;
  }
}

TEST_F(NuScenesTest, ChunkedParsingReadsTheSameTables) {
  // Tiny chunks: every table is cut into many pieces parsed on two threads.
  LoadOptions options;
  options.num_threads = 2;
  options.chunk_bytes = 300;
  ASSERT_OK_AND_ASSIGN(auto chunked, NuScenes::Load(dir_, kVersion, options));
  for (const char* table :
       {"category", "attribute", "visibility", "instance", "sensor", "calibrated_sensor",
        "ego_pose", "log", "scene", "sample", "sample_data", "sample_annotation", "map"}) {
    EXPECT_EQ(*TableJson(chunked->tables(), table), *ReadFileToString(TablePath(table))) << table;
  }
  // A bad record deep in a chunked table still names its true index: break record 20.
  std::string text = *ReadFileToString(TablePath("sample_data"));
  size_t at = 0;
  for (int k = 0; k <= 20; ++k) at = text.find("\"timestamp\":", at + 1);
  ASSERT_NE(at, std::string::npos);
  text.insert(at + 12, "\"x\", \"was\": ");
  ASSERT_OK(WriteFileAtomically(TablePath("sample_data"), text));
  EXPECT_THAT(NuScenes::Load(dir_, kVersion, options),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       AllOf(HasSubstr("sample_data.json: record 20 "), HasSubstr("timestamp"))));
}

TEST_F(NuScenesTest, ReverseIndicesMatchTheDevkit) {
  ASSERT_OK_AND_ASSIGN(auto nusc, Load());
  const std::vector<int32_t> samples = nusc->SceneSamples(0);
  ASSERT_EQ(samples.size(), 6u);
  for (size_t k = 1; k < samples.size(); ++k) {
    EXPECT_GT(nusc->samples()[samples[k]].timestamp_us,
              nusc->samples()[samples[k - 1]].timestamp_us);
  }
  // sample['data'][channel] is the keyframe sample_data, not the sweep that also names it.
  const int32_t lidar = nusc->SampleDataOf(samples[2], "LIDAR_TOP");
  ASSERT_NE(lidar, kNone);
  EXPECT_TRUE(nusc->sample_data()[lidar].is_key_frame);
  EXPECT_EQ(nusc->sample_data()[lidar].timestamp_us, nusc->samples()[samples[2]].timestamp_us);
  EXPECT_EQ(nusc->SensorOf(nusc->sample_data()[lidar]).channel, "LIDAR_TOP");
  EXPECT_NE(nusc->SampleDataOf(samples[2], "CAM_BACK_LEFT"), kNone);
  EXPECT_EQ(nusc->SampleDataOf(samples[2], "RADAR_FRONT"), kNone);
  // The sweep before keyframe 2 is its prev.
  const int32_t sweep = nusc->sample_data()[lidar].prev;
  ASSERT_NE(sweep, kNone);
  EXPECT_FALSE(nusc->sample_data()[sweep].is_key_frame);
  // sample['anns'] in file order: the car then the truck at sample 0, the car alone at 5.
  const auto anns0 = nusc->SampleAnnotations(samples[0]);
  ASSERT_EQ(anns0.size(), 2u);
  EXPECT_LT(anns0[0], anns0[1]);
  EXPECT_EQ(nusc->CategoryNameOf(nusc->sample_annotations()[anns0[0]]), "vehicle.car");
  EXPECT_EQ(nusc->CategoryNameOf(nusc->sample_annotations()[anns0[1]]), "vehicle.truck");
  EXPECT_EQ(nusc->SampleAnnotations(samples[5]).size(), 1u);
  // The instance's chain, first to last.
  const std::vector<int32_t> chain = nusc->InstanceAnnotations(car_);
  ASSERT_EQ(chain.size(), 6u);
  EXPECT_EQ(chain.front(), nusc->instances()[car_].first_annotation);
  EXPECT_EQ(chain.back(), nusc->instances()[car_].last_annotation);
  // Tokens are unique per table only: an ego_pose shares its sample_data's token.
  EXPECT_EQ(nusc->ego_poses()[nusc->sample_data()[lidar].ego_pose].token,
            nusc->sample_data()[lidar].token);
  EXPECT_EQ(nusc->FindSampleData(nusc->sample_data()[lidar].token), lidar);
  EXPECT_EQ(nusc->FindSceneByName("scene-0061"), 0);
}

// Every resolved link names the record whose token the file gives.
template <typename Record>
void ExpectLink(const std::vector<Record>& table, int32_t index, const Token& token,
                const std::string& what) {
  if (token.is_null()) {
    EXPECT_EQ(index, kNone) << what;
  } else {
    ASSERT_GE(index, 0) << what;
    ASSERT_LT(index, static_cast<int32_t>(table.size())) << what;
    EXPECT_EQ(table[index].token, token) << what;
  }
}

void ExpectLinksMatchTokens(const NuScenes& nusc) {
  for (const SampleData& r : nusc.sample_data()) {
    ExpectLink(nusc.samples(), r.sample, r.sample_token, "sample_data.sample");
    ExpectLink(nusc.ego_poses(), r.ego_pose, r.ego_pose_token, "sample_data.ego_pose");
    ExpectLink(nusc.calibrated_sensors(), r.calibrated_sensor, r.calibrated_sensor_token,
               "sample_data.calibrated_sensor");
    ExpectLink(nusc.sample_data(), r.prev, r.prev_token, "sample_data.prev");
    ExpectLink(nusc.sample_data(), r.next, r.next_token, "sample_data.next");
  }
  for (const SampleAnnotation& r : nusc.sample_annotations()) {
    ExpectLink(nusc.samples(), r.sample, r.sample_token, "sample_annotation.sample");
    ExpectLink(nusc.instances(), r.instance, r.instance_token, "sample_annotation.instance");
    ExpectLink(nusc.sample_annotations(), r.prev, r.prev_token, "sample_annotation.prev");
    ExpectLink(nusc.sample_annotations(), r.next, r.next_token, "sample_annotation.next");
  }
  for (const Sample& r : nusc.samples()) {
    ExpectLink(nusc.samples(), r.prev, r.prev_token, "sample.prev");
    ExpectLink(nusc.samples(), r.next, r.next_token, "sample.next");
    ExpectLink(nusc.scenes(), r.scene, r.scene_token, "sample.scene");
  }
  for (const Instance& r : nusc.instances()) {
    ExpectLink(nusc.sample_annotations(), r.first_annotation, r.first_annotation_token,
               "instance.first_annotation");
    ExpectLink(nusc.sample_annotations(), r.last_annotation, r.last_annotation_token,
               "instance.last_annotation");
  }
}

std::vector<Token> Tokens(const NuScenes& nusc, const std::vector<int32_t>& annotations) {
  std::vector<Token> out;
  for (int32_t a : annotations) out.push_back(nusc.sample_annotations()[a].token);
  return out;
}

// The loader resolves most links from a record's neighbours (sample_data of one sensor, the
// annotations of one instance, ego_pose[i] for sample_data[i]) before it hashes. Tables in
// another order must resolve the same, on one thread and on several.
class NuScenesOrderTest : public ::testing::Test {
 protected:
  // Over 4,096 sample_data and annotations, so that two threads resolve in two blocks.
  NuScenesOrderTest() : data_(/*num_samples=*/300, /*sweeps_between=*/9) {
    std::uniform_real_distribution<double> uniform(-30, 30);
    for (int car = 0; car < 15; ++car) {
      data_.AddCar({100 + uniform(rng_), 200 + uniform(rng_), 0.8}, {uniform(rng_) / 5, 0});
    }
    const ::testing::TestInfo* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = absl::StrCat(std::getenv("TEST_TMPDIR"), "/", info->name());
    data_.Write(dir_);
  }
  // The tables with the big ones each in a random order; their filenames point into data_.
  Tables Shuffled() {
    Tables shuffled = data_.builder.tables();
    std::shuffle(shuffled.sample_data.begin(), shuffled.sample_data.end(), rng_);
    std::shuffle(shuffled.ego_pose.begin(), shuffled.ego_pose.end(), rng_);
    std::shuffle(shuffled.sample_annotation.begin(), shuffled.sample_annotation.end(), rng_);
    std::shuffle(shuffled.sample.begin(), shuffled.sample.end(), rng_);
    std::shuffle(shuffled.instance.begin(), shuffled.instance.end(), rng_);
    return shuffled;
  }

  std::mt19937 rng_{7};
  SmallDataset data_;
  std::string dir_;
};

TEST_F(NuScenesOrderTest, RecordsInAnyOrderResolveTheSame) {
  const std::string& dir = dir_;
  ASSERT_OK_AND_ASSIGN(auto ordered, NuScenes::Load(dir, kVersion));
  ASSERT_GT(ordered->sample_data().size(), 4096u);
  ASSERT_GT(ordered->sample_annotations().size(), 4096u);
  ExpectLinksMatchTokens(*ordered);

  ASSERT_OK(WriteTables(dir, kVersion, Shuffled()));
  for (int threads : {1, 2}) {
    LoadOptions options;
    options.num_threads = threads;
    options.chunk_bytes = 64 << 10;
    ASSERT_OK_AND_ASSIGN(auto nusc, NuScenes::Load(dir, kVersion, options));
    ExpectLinksMatchTokens(*nusc);
    // The same chains and reverse indices, token for token.
    for (const Instance& instance : ordered->instances()) {
      const int32_t i = nusc->FindInstance(instance.token);
      ASSERT_NE(i, kNone);
      EXPECT_EQ(
          Tokens(*nusc, nusc->InstanceAnnotations(i)),
          Tokens(*ordered, ordered->InstanceAnnotations(ordered->FindInstance(instance.token))));
    }
    for (const Sample& sample : ordered->samples()) {
      const int32_t s = nusc->FindSample(sample.token);
      ASSERT_NE(s, kNone);
      const int32_t lidar = nusc->SampleDataOf(s, "LIDAR_TOP");
      ASSERT_NE(lidar, kNone);
      EXPECT_EQ(
          nusc->sample_data()[lidar].token,
          ordered
              ->sample_data()[ordered->SampleDataOf(ordered->FindSample(sample.token), "LIDAR_TOP")]
              .token);
      auto tokens_of = [](const NuScenes& n, int32_t sample_index) {
        std::vector<Token> out;
        for (int32_t a : n.SampleAnnotations(sample_index)) {
          out.push_back(n.sample_annotations()[a].token);
        }
        std::sort(out.begin(), out.end());
        return out;
      };
      EXPECT_EQ(tokens_of(*nusc, s), tokens_of(*ordered, ordered->FindSample(sample.token)));
    }
  }
}

TEST_F(NuScenesOrderTest, FirstBadLinkInFileOrderIsNamed) {
  // Record 100's prev names nothing (a link looked up in a batch), record 110's sample_token
  // names nothing (resolved at once): a sequential reader meets record 100 first.
  Tables tables = Shuffled();
  tables.sample_data[100].prev_token = Token(1, 2);
  tables.sample_data[110].sample_token = Token(3, 4);
  tables.sample_annotation[4000].next_token = Token(5, 6);
  ASSERT_OK(WriteTables(dir_, kVersion, tables));
  for (int threads : {1, 2}) {
    LoadOptions options;
    options.num_threads = threads;
    EXPECT_THAT(NuScenes::Load(dir_, kVersion, options),
                StatusIs(absl::StatusCode::kInvalidArgument,
                         AllOf(HasSubstr("sample_data.json: record 100 (token " +
                                         tables.sample_data[100].token.ToString()),
                               HasSubstr("field 'prev' = " + Token(1, 2).ToString() +
                                         " names no record of sample_data.json"))))
        << threads;
    tables.sample_data[100].prev_token = tables.sample_data[100].token;  // now a valid link
    tables.sample_data[110].sample_token = tables.sample_data[111].sample_token;
  }
  // Once sample_data is sound, the annotation's next is named.
  ASSERT_OK(WriteTables(dir_, kVersion, tables));
  EXPECT_THAT(NuScenes::Load(dir_, kVersion),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       AllOf(HasSubstr("sample_annotation.json: record 4000 "),
                             HasSubstr("field 'next' = " + Token(5, 6).ToString()))));
}

TEST_F(NuScenesTest, RepeatedEgoPoseTokenIsAnError) {
  // One more ego_pose than sample_data, repeating the first one's token.
  Tables tables = data_.builder.tables();
  tables.ego_pose.push_back(tables.ego_pose[0]);
  ASSERT_OK(WriteTables(dir_, kVersion, tables));
  EXPECT_THAT(Load(), StatusIs(absl::StatusCode::kInvalidArgument,
                               AllOf(HasSubstr("ego_pose.json: record " +
                                               std::to_string(tables.ego_pose.size() - 1)),
                                     HasSubstr("repeats record 0"))));
}

TEST_F(NuScenesTest, FieldsTheSchemaDoesNotNameAreIgnored) {
  Corrupt("sample", "\"timestamp\":", "\"extra_field\": {\"nested\": [1, 2]}, \"timestamp\":");
  Corrupt("sample_annotation", "\"num_radar_pts\":", "\"score\": 0.5, \"num_radar_pts\":");
  EXPECT_OK(Load().status());
}

TEST_F(NuScenesTest, EscapedKeysAreTheSameKeys) {
  // JSON allows escapes in keys: "timest\u0061mp" is "timestamp" (matched on a slower path).
  ASSERT_OK_AND_ASSIGN(auto plain, Load());
  Corrupt("sample", "\"timestamp\":", "\"timest\\u0061mp\":");
  Corrupt("sample_data", "\"token\":", "\"\\u0074oken\":");
  ASSERT_OK_AND_ASSIGN(auto escaped, Load());
  EXPECT_EQ(escaped->samples()[0].timestamp_us, plain->samples()[0].timestamp_us);
  EXPECT_EQ(escaped->sample_data()[0].token, plain->sample_data()[0].token);
}

TEST_F(NuScenesTest, MissingTableNamesIt) {
  ASSERT_EQ(std::remove(TablePath("visibility").c_str()), 0);
  EXPECT_THAT(Load(), StatusIs(absl::StatusCode::kNotFound,
                               AllOf(HasSubstr("visibility.json"), HasSubstr("missing"))));
}

TEST_F(NuScenesTest, SeveralMissingTablesAreAllNamed) {
  ASSERT_EQ(std::remove(TablePath("log").c_str()), 0);
  ASSERT_EQ(std::remove(TablePath("visibility").c_str()), 0);
  EXPECT_THAT(Load(), StatusIs(absl::StatusCode::kNotFound,
                               AllOf(HasSubstr("visibility.json: table visibility is missing"),
                                     HasSubstr("log.json: table log is missing"),
                                     ::testing::Not(HasSubstr("annotations = false")))));
}

// A dataroot with no ground truth: sample_annotation.json and instance.json deleted.
class NoAnnotationsTest : public NuScenesTest {
 protected:
  void SetUp() override {
    NuScenesTest::SetUp();
    ASSERT_OK_AND_ASSIGN(full_, Load());
    ASSERT_EQ(std::remove(TablePath("sample_annotation").c_str()), 0);
    ASSERT_EQ(std::remove(TablePath("instance").c_str()), 0);
  }
  absl::StatusOr<std::unique_ptr<NuScenes>> LoadWithout(int threads = 2,
                                                        int64_t chunk_bytes = int64_t{4} << 20) {
    LoadOptions options;
    options.num_threads = threads;
    options.chunk_bytes = chunk_bytes;
    options.annotations = false;
    return NuScenes::Load(dir_, kVersion, options);
  }
  std::unique_ptr<NuScenes> full_;
};

TEST_F(NoAnnotationsTest, LoadsEverythingButTheGroundTruth) {
  // The full load had ground truth at every sample, so that empty spans below mean something.
  ASSERT_EQ(full_->sample_annotations().size(), 9u);
  ASSERT_EQ(full_->instances().size(), 2u);
  EXPECT_TRUE(full_->annotations_loaded());
  // One thread, two, and tiny chunks on two: the same tables each time.
  for (const auto& [threads, chunk_bytes] : std::vector<std::pair<int, int64_t>>{
           {1, int64_t{4} << 20}, {2, int64_t{4} << 20}, {2, 300}}) {
    SCOPED_TRACE(absl::StrCat(threads, " threads, chunks of ", chunk_bytes, " bytes"));
    ASSERT_OK_AND_ASSIGN(auto nusc, LoadWithout(threads, chunk_bytes));
    EXPECT_FALSE(nusc->annotations_loaded());
    EXPECT_TRUE(nusc->sample_annotations().empty());
    EXPECT_TRUE(nusc->instances().empty());
    for (const char* table : {"category", "attribute", "visibility", "sensor", "calibrated_sensor",
                              "ego_pose", "log", "scene", "sample", "sample_data", "map"}) {
      EXPECT_EQ(*TableJson(nusc->tables(), table), *TableJson(full_->tables(), table)) << table;
    }
    EXPECT_EQ(*TableJson(nusc->tables(), "sample_annotation"), *TableJson({}, "sample_annotation"));
    EXPECT_EQ(*TableJson(nusc->tables(), "instance"), *TableJson({}, "instance"));
    // Resolved links and the values behind them, record by record.
    ASSERT_EQ(nusc->sample_data().size(), full_->sample_data().size());
    for (size_t i = 0; i < full_->sample_data().size(); ++i) {
      const SampleData& a = nusc->sample_data()[i];
      const SampleData& b = full_->sample_data()[i];
      EXPECT_EQ(a.token, b.token);
      EXPECT_EQ(a.sample, b.sample);
      EXPECT_EQ(a.ego_pose, b.ego_pose);
      EXPECT_EQ(a.calibrated_sensor, b.calibrated_sensor);
      EXPECT_EQ(a.prev, b.prev);
      EXPECT_EQ(a.next, b.next);
      EXPECT_EQ(a.timestamp_us, b.timestamp_us);
      EXPECT_EQ(a.filename, b.filename);
      EXPECT_EQ(nusc->PathOf(a), full_->PathOf(b));
      EXPECT_EQ(nusc->SensorOf(a).channel, full_->SensorOf(b).channel);
      EXPECT_EQ(nusc->FindSampleData(b.token), static_cast<int32_t>(i));
    }
    ASSERT_EQ(nusc->ego_poses().size(), full_->ego_poses().size());
    for (size_t i = 0; i < full_->ego_poses().size(); ++i) {
      EXPECT_EQ(nusc->ego_poses()[i].translation, full_->ego_poses()[i].translation);
      EXPECT_EQ(nusc->ego_poses()[i].rotation, full_->ego_poses()[i].rotation);
      EXPECT_EQ(nusc->ego_poses()[i].timestamp_us, full_->ego_poses()[i].timestamp_us);
    }
    ASSERT_EQ(nusc->samples().size(), full_->samples().size());
    EXPECT_EQ(nusc->SceneSamples(0), full_->SceneSamples(0));
    EXPECT_EQ(nusc->FindSceneByName("scene-0061"), 0);
    for (size_t s = 0; s < full_->samples().size(); ++s) {
      const int32_t sample = static_cast<int32_t>(s);
      EXPECT_EQ(nusc->samples()[s].timestamp_us, full_->samples()[s].timestamp_us);
      EXPECT_EQ(nusc->samples()[s].prev, full_->samples()[s].prev);
      EXPECT_EQ(nusc->samples()[s].next, full_->samples()[s].next);
      EXPECT_EQ(nusc->FindSample(full_->samples()[s].token), sample);
      for (const char* channel : {"LIDAR_TOP", "CAM_FRONT", "CAM_BACK_LEFT", "RADAR_FRONT"}) {
        EXPECT_EQ(nusc->SampleDataOf(sample, channel), full_->SampleDataOf(sample, channel))
            << channel;
      }
      EXPECT_FALSE(full_->SampleAnnotations(sample).empty());
      EXPECT_TRUE(nusc->SampleAnnotations(sample).empty());
    }
    // The ground truth's tokens name nothing.
    for (const SampleAnnotation& a : full_->sample_annotations()) {
      EXPECT_EQ(nusc->FindSampleAnnotation(a.token), kNone);
    }
    for (const Instance& i : full_->instances()) EXPECT_EQ(nusc->FindInstance(i.token), kNone);
  }
}

TEST_F(NoAnnotationsTest, WithAnnotationsTheSameDatarootIsNotFound) {
  EXPECT_THAT(Load(), StatusIs(absl::StatusCode::kNotFound,
                               AllOf(HasSubstr("sample_annotation.json: table sample_annotation "
                                               "is missing"),
                                     HasSubstr("instance.json: table instance is missing"),
                                     HasSubstr("LoadOptions::annotations = false"))));
}

TEST_F(NoAnnotationsTest, GroundTruthFilesThatAreThereAreNotRead) {
  // Malformed ground truth: a load that reads it fails, one without annotations never opens it.
  ASSERT_OK(WriteFileAtomically(TablePath("sample_annotation"), "not json"));
  ASSERT_OK(WriteFileAtomically(TablePath("instance"), "[{\"token\": 7}]"));
  EXPECT_THAT(Load(), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("sample_annotation")));
  ASSERT_OK_AND_ASSIGN(auto nusc, LoadWithout());
  EXPECT_TRUE(nusc->sample_annotations().empty());
  EXPECT_TRUE(nusc->instances().empty());
  EXPECT_EQ(*TableJson(nusc->tables(), "sample_data"), *TableJson(full_->tables(), "sample_data"));
}

TEST_F(NoAnnotationsTest, OtherTablesAreStillRequiredAndChecked) {
  // The attribute table (read with sample_annotation in a full load) is still required.
  ASSERT_EQ(std::remove(TablePath("attribute").c_str()), 0);
  EXPECT_THAT(LoadWithout(), StatusIs(absl::StatusCode::kNotFound,
                                      AllOf(HasSubstr("attribute.json: table attribute is missing"),
                                            ::testing::Not(HasSubstr("sample_annotation")))));
}

TEST_F(NoAnnotationsTest, LinksOfTheRemainingTablesAreStillResolved) {
  const std::string sample_token = data_.builder.tables().sample[3].token.ToString();
  Corrupt("sample_data", "\"sample_token\":\"" + sample_token,
          "\"sample_token\": \"" + std::string(32, 'f'));
  EXPECT_THAT(LoadWithout(),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       AllOf(HasSubstr("sample_data.json"), HasSubstr("field 'sample_token'"),
                             HasSubstr("names no record of sample.json"))));
}

TEST_F(NuScenesTest, MissingVersionFolder) {
  EXPECT_THAT(NuScenes::Load(dir_, "v1.0-nope"),
              StatusIs(absl::StatusCode::kNotFound, HasSubstr("v1.0-nope")));
}

TEST_F(NuScenesTest, MalformedJsonNamesTheFile) {
  Corrupt("sample", "}", "");
  EXPECT_THAT(Load(), StatusIs(absl::StatusCode::kInvalidArgument,
                               AllOf(HasSubstr("sample.json"), HasSubstr("malformed JSON"))));
}

TEST_F(NuScenesTest, NotAnArrayIsMalformed) {
  ASSERT_OK(WriteFileAtomically(TablePath("log"), "{\"token\": 1}"));
  EXPECT_THAT(Load(), StatusIs(absl::StatusCode::kInvalidArgument,
                               AllOf(HasSubstr("log.json"), HasSubstr("array"))));
}

TEST_F(NuScenesTest, TrailingContentIsMalformed) {
  std::string text = *ReadFileToString(TablePath("sensor"));
  ASSERT_OK(WriteFileAtomically(TablePath("sensor"), text + "[]"));
  EXPECT_THAT(Load(), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("sensor.json")));
}

TEST_F(NuScenesTest, MissingFieldNamesRecordAndField) {
  Corrupt("ego_pose", "\"timestamp\":", "\"time\":");
  EXPECT_THAT(Load(), StatusIs(absl::StatusCode::kInvalidArgument,
                               AllOf(HasSubstr("ego_pose.json"), HasSubstr("record 0"),
                                     HasSubstr("field 'timestamp' is missing"))));
}

TEST_F(NuScenesTest, WrongTypeNamesRecordTokenAndField) {
  const std::string token = data_.builder.tables().sample_annotation[0].token.ToString();
  Corrupt("sample_annotation", "\"num_lidar_pts\":50", "\"num_lidar_pts\": \"fifty\"");
  EXPECT_THAT(Load(), StatusIs(absl::StatusCode::kInvalidArgument,
                               AllOf(HasSubstr("sample_annotation.json"), HasSubstr("record 0"),
                                     HasSubstr(token), HasSubstr("num_lidar_pts"),
                                     HasSubstr("not an integer"))));
}

TEST_F(NuScenesTest, WrongArrayLengthNamesTheField) {
  Corrupt("calibrated_sensor", "\"rotation\":[", "\"rotation\": [0.5, ");
  EXPECT_THAT(Load(), StatusIs(absl::StatusCode::kInvalidArgument,
                               AllOf(HasSubstr("calibrated_sensor.json"), HasSubstr("rotation"),
                                     HasSubstr("5 elements, not 4"))));
}

TEST_F(NuScenesTest, DanglingTokenNamesFieldAndTargetTable) {
  const std::string sample_token = data_.builder.tables().sample[3].token.ToString();
  Corrupt("sample_annotation", "\"sample_token\":\"" + sample_token,
          "\"sample_token\": \"" + std::string(32, 'f'));
  EXPECT_THAT(Load(),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       AllOf(HasSubstr("sample_annotation.json"), HasSubstr("field 'sample_token'"),
                             HasSubstr("names no record of sample.json"))));
}

TEST_F(NuScenesTest, MalformedTokenNamesTheField) {
  const std::string token = data_.builder.tables().scene[0].log_token.ToString();
  Corrupt("scene", token, "not-a-token");
  EXPECT_THAT(Load(), StatusIs(absl::StatusCode::kInvalidArgument,
                               AllOf(HasSubstr("scene.json"), HasSubstr("log_token"))));
}

TEST_F(NuScenesTest, DuplicateTokenIsAnError) {
  const Tables& t = data_.builder.tables();
  Corrupt("sample", t.sample[1].token.ToString() + "\",\"timestamp",
          t.sample[0].token.ToString() + "\",\"timestamp");
  EXPECT_THAT(Load(), StatusIs(absl::StatusCode::kInvalidArgument,
                               AllOf(HasSubstr("sample.json"), HasSubstr("repeats record 0"))));
}

TEST_F(NuScenesTest, SchemaFieldsRoundTripThroughTheWriter) {
  // An optional field of the schema (category.description) is read and written back as it was,
  // escapes included.
  Corrupt("category", "\"description\":\"\"", "\"description\":\"a \\\"quoted\\\"\\ttext\"");
  ASSERT_OK_AND_ASSIGN(auto nusc, Load());
  EXPECT_EQ(nusc->categories()[0].description, "a \"quoted\"\ttext");
  ASSERT_OK_AND_ASSIGN(const std::string json, TableJson(nusc->tables(), "category"));
  EXPECT_EQ(json, *ReadFileToString(TablePath("category")));
}

TEST_F(NuScenesTest, TokensOfOtherFormsLoadAndResolve) {
  // Lyft Level 5's 64 hex digits for a sample, a converter's UUID for a scene and a name for
  // an instance, replaced wherever the tables name them.
  const Tables& t = data_.builder.tables();
  const std::string sample = t.sample[1].token.ToString(), scene = t.scene[0].token.ToString(),
                    instance = t.instance[0].token.ToString();
  const std::string lyft(64, 'a'), uuid = "123e4567-e89b-12d3-a456-426614174000", name = "Car_0007";
  for (const char* table : {"scene", "sample", "sample_data", "sample_annotation", "instance"}) {
    std::string text = *ReadFileToString(TablePath(table));
    text = absl::StrReplaceAll(text, {{"\"" + sample + "\"", "\"" + lyft + "\""},
                                      {"\"" + scene + "\"", "\"" + uuid + "\""},
                                      {"\"" + instance + "\"", "\"" + name + "\""}});
    ASSERT_OK(WriteFileAtomically(TablePath(table), text));
  }
  ASSERT_OK_AND_ASSIGN(auto nusc, Load());
  ASSERT_OK_AND_ASSIGN(const Token lyft_token, Token::Parse(lyft));
  ASSERT_OK_AND_ASSIGN(const Token uuid_token, Token::Parse(uuid));
  ASSERT_OK_AND_ASSIGN(const Token name_token, Token::Parse(name));
  const int32_t s = nusc->FindSample(lyft_token);
  ASSERT_EQ(s, 1);
  EXPECT_EQ(nusc->samples()[s].token.ToString(), lyft);  // printed back exactly
  EXPECT_EQ(nusc->samples()[s].scene, nusc->FindScene(uuid_token));
  EXPECT_EQ(nusc->samples()[0].next, 1);  // links through the new token resolve
  EXPECT_EQ(nusc->FindInstance(name_token), 0);
  EXPECT_EQ(nusc->InstanceAnnotations(0).size(), t.instance[0].nbr_annotations + 0u);
  ASSERT_OK_AND_ASSIGN(const std::string written, TableJson(nusc->tables(), "sample"));
  EXPECT_NE(written.find("\"" + lyft + "\""), std::string::npos);
}

TEST_F(NuScenesTest, WriterRefusesNonFiniteNumbersNamingTheField) {
  Tables tables = data_.builder.tables();
  tables.sample_annotation[2].translation[1] = std::nan("");
  EXPECT_THAT(TableJson(tables, "sample_annotation"),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       AllOf(HasSubstr("sample_annotation.json: record 2 (token " +
                                       tables.sample_annotation[2].token.ToString()),
                             HasSubstr("/translation/1"))));
  EXPECT_THAT(TableJson(tables, "no_such_table"),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("no_such_table")));
}

TEST_F(NuScenesTest, MapTableMustCoverLogsAndFilesMustExist) {
  ASSERT_EQ(std::remove(absl::StrCat(dir_, "/maps/handmade.png").c_str()), 0);
  EXPECT_THAT(Load(), StatusIs(absl::StatusCode::kNotFound,
                               AllOf(HasSubstr("map.json"), HasSubstr("handmade.png"))));
}

TEST_F(NuScenesTest, EmptyMapTableIsRefused) {
  ASSERT_OK(WriteFileAtomically(TablePath("map"), "[]"));
  EXPECT_THAT(Load(),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("map table is empty")));
}

TEST_F(NuScenesTest, LogWithoutMapIsRefused) {
  const std::string log = data_.builder.tables().log[0].token.ToString();
  Corrupt("map", "\"log_tokens\":[\"" + log + "\"]", "\"log_tokens\": []");
  EXPECT_THAT(Load(), StatusIs(absl::StatusCode::kInvalidArgument,
                               AllOf(HasSubstr("log.json"), HasSubstr(log))));
}

TEST_F(NuScenesTest, CameraNeedsIntrinsicAndImageSize) {
  Corrupt("sample_data", "\"width\":1600", "\"width\": 0");
  EXPECT_THAT(Load(), StatusIs(absl::StatusCode::kInvalidArgument,
                               AllOf(HasSubstr("sample_data.json"), HasSubstr("'width'"),
                                     HasSubstr("CAM_"))));
}

TEST_F(NuScenesTest, CameraWithoutIntrinsicIsRefused) {
  std::string text = *ReadFileToString(TablePath("calibrated_sensor"));
  const size_t at = text.find("\"camera_intrinsic\":[[");
  ASSERT_NE(at, std::string::npos);
  const size_t end = text.find("]]", at);
  text.replace(at, end + 2 - at, "\"camera_intrinsic\": []");
  ASSERT_OK(WriteFileAtomically(TablePath("calibrated_sensor"), text));
  EXPECT_THAT(Load(),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       AllOf(HasSubstr("calibrated_sensor.json"), HasSubstr("camera_intrinsic"))));
}

}  // namespace
}  // namespace bevel::nuscenes
