// Pictures and the tensor of one keyframe's BEV, and crops around its cars.
//   bazel run //tools:render_bev -- --dataroot=data/synthetic --version=v1.0-synthetic-mini
//       --sample=TOKEN --out_dir=/tmp/bev
//   bazel run //tools:render_bev -- --pcd=points.pcd.bin [--sensor_to_ego=16 numbers]
//       --out_dir=/tmp/bev
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "base/cli.h"
#include "base/file.h"
#include "base/geometry/rigid_transform.h"
#include "base/npy.h"
#include "base/status_macros.h"
#include "base/textproto.h"
#include "datasets/nuscenes/labels.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/point_cloud.h"
#include "datasets/nuscenes/sweeps.h"
#include "estimation/box_noise.h"
#include "perception/bev/bev_rasterizer.h"
#include "perception/bev/bev_render.h"

ABSL_FLAG(std::string, dataroot, "", "nuScenes dataroot (with --version and --sample).");
ABSL_FLAG(std::string, version, "v1.0-synthetic-mini", "Table folder under the dataroot.");
ABSL_FLAG(std::string, sample, "",
          "Keyframe sample token (default: the first keyframe of the "
          "first scene).");
ABSL_FLAG(std::string, pcd, "",
          "A bare .pcd.bin instead of a dataroot: points taken as in the "
          "ego frame unless --sensor_to_ego is given.");
ABSL_FLAG(std::string, sensor_to_ego, "",
          "4 x 4 transform from the .pcd.bin's frame to the ego "
          "frame, 16 comma-separated numbers, row-major.");
ABSL_FLAG(std::string, out_dir, "runs/bev", "Where bev.npy and the PNGs go.");
ABSL_FLAG(std::string, channels, "0,2,4,5,10", "BEV channels to draw (SPEC.md order).");
ABSL_FLAG(std::string, config, "", "BevConfig text proto (the flags below override it).");
ABSL_FLAG(double, extent_m, -1, "Grid side, m (default 100).");
ABSL_FLAG(double, cell_size_m, -1, "Cell side, m (default 0.2).");
ABSL_FLAG(int32_t, nsweeps, -1, "Sweeps per keyframe (default 10).");
ABSL_FLAG(int32_t, crops, 4, "Crops to draw, of the cars nearest the ego (dataroot mode).");
ABSL_FLAG(uint64_t, noise_seed, 7,
          "Seed of the SPEC.md section 7 box noise for the noisy boxes (dataroot mode).");

namespace {

using bevel::bev::BevConfig;
using bevel::bev::BevImage;
using bevel::bev::DrawnBox;

absl::StatusOr<BevConfig> Config() {
  BevConfig config;
  if (!absl::GetFlag(FLAGS_config).empty()) {
    BEVEL_RETURN_IF_ERROR(
        bevel::LoadTextProto(bevel::ResolveUserPath(absl::GetFlag(FLAGS_config)), &config));
  }
  if (absl::GetFlag(FLAGS_extent_m) > 0) config.set_extent_m(absl::GetFlag(FLAGS_extent_m));
  if (absl::GetFlag(FLAGS_cell_size_m) > 0) {
    config.set_cell_size_m(absl::GetFlag(FLAGS_cell_size_m));
  }
  if (absl::GetFlag(FLAGS_nsweeps) > 0) config.set_nsweeps(absl::GetFlag(FLAGS_nsweeps));
  BEVEL_RETURN_IF_ERROR(bevel::bev::ResolveBevConfig(&config));
  return config;
}

absl::StatusOr<bevel::geometry::RigidTransform> SensorToEgo() {
  const std::string text = absl::GetFlag(FLAGS_sensor_to_ego);
  if (text.empty()) return bevel::geometry::RigidTransform();
  std::vector<std::string> parts = absl::StrSplit(text, ',');
  if (parts.size() != 16) {
    return absl::InvalidArgumentError(
        absl::StrCat("--sensor_to_ego: ", parts.size(), " numbers, not 16"));
  }
  Eigen::Matrix4d m;
  for (int i = 0; i < 16; ++i) {
    if (!absl::SimpleAtod(parts[i], &m(i / 4, i % 4)) || !std::isfinite(m(i / 4, i % 4))) {
      return absl::InvalidArgumentError(
          absl::StrCat("--sensor_to_ego: number ", i + 1, " ('", parts[i], "') is not finite"));
    }
  }
  return bevel::geometry::RigidTransform::FromMatrix(m);
}

// The --channels list, each checked against the BEV's channels.
absl::StatusOr<std::vector<int>> Channels(const BevConfig& config) {
  std::vector<int> channels;
  for (absl::string_view c :
       absl::StrSplit(absl::GetFlag(FLAGS_channels), ',', absl::SkipWhitespace())) {
    int ch;
    if (!absl::SimpleAtoi(c, &ch) || ch < 0 || ch >= bevel::bev::NumChannels(config)) {
      return absl::InvalidArgumentError(
          absl::StrCat("--channels: '", c, "' is not in 0..", bevel::bev::NumChannels(config) - 1));
    }
    channels.push_back(ch);
  }
  return channels;
}

// What is drawn: the keyframe's points (ego frame), the crops' points, the boxes to draw, and
// the cars with their noisy boxes.
struct Keyframe {
  bevel::nuscenes::PointCloud cloud, crop_cloud;
  std::vector<DrawnBox> boxes;
  std::vector<bevel::geometry::Box3d> cars;
  std::vector<bevel::estimation::BoxState> noisy_cars;  // the model's input boxes
  std::string title;
};

// A bare .pcd.bin (--pcd), moved into the ego frame by --sensor_to_ego: no boxes.
absl::StatusOr<Keyframe> FromPcd() {
  Keyframe k;
  const std::string path = bevel::ResolveUserPath(absl::GetFlag(FLAGS_pcd));
  BEVEL_ASSIGN_OR_RETURN(k.cloud, bevel::nuscenes::ReadPcdBin(path));
  BEVEL_ASSIGN_OR_RETURN(const auto T, SensorToEgo());
  T.TransformPoints(k.cloud.xyzi.data(), k.cloud.size(), bevel::nuscenes::PointCloud::kStride);
  k.title = path.substr(path.rfind('/') + 1);
  return k;
}

// A dataroot's sample (--sample, else the first scene's first): its sweeps, its annotated
// boxes and its cars' noisy boxes.
absl::StatusOr<Keyframe> FromDataset(const BevConfig& config) {
  if (absl::GetFlag(FLAGS_dataroot).empty()) {
    return absl::InvalidArgumentError("give --dataroot (and --sample) or --pcd (see --help)");
  }
  Keyframe k;
  BEVEL_ASSIGN_OR_RETURN(auto nusc, bevel::nuscenes::NuScenes::Load(
                                        bevel::ResolveUserPath(absl::GetFlag(FLAGS_dataroot)),
                                        absl::GetFlag(FLAGS_version)));
  int32_t sample = nusc->samples().empty() ? bevel::nuscenes::kNone : 0;
  if (!absl::GetFlag(FLAGS_sample).empty()) {
    BEVEL_ASSIGN_OR_RETURN(auto token, bevel::nuscenes::Token::Parse(absl::GetFlag(FLAGS_sample)));
    sample = nusc->FindSample(token);
    if (sample == bevel::nuscenes::kNone) {
      return absl::NotFoundError(
          absl::StrCat("--sample: ", absl::GetFlag(FLAGS_sample), " is no sample"));
    }
  } else if (!nusc->scenes().empty()) {
    sample = nusc->SceneSamples(0)[0];
  }
  if (sample == bevel::nuscenes::kNone) return absl::NotFoundError("the dataset has no sample");
  bevel::nuscenes::SweepOptions options;
  options.nsweeps = config.nsweeps();
  options.frame = bevel::nuscenes::SweepFrame::kReferenceEgo;
  BEVEL_ASSIGN_OR_RETURN(k.cloud, bevel::nuscenes::AccumulateSweeps(*nusc, sample, options));
  options.nsweeps = 3;
  BEVEL_ASSIGN_OR_RETURN(k.crop_cloud, bevel::nuscenes::AccumulateSweeps(*nusc, sample, options));
  const int32_t lidar = nusc->SampleDataOf(sample, "LIDAR_TOP");
  const auto& ego = nusc->ego_poses()[nusc->sample_data()[lidar].ego_pose];
  for (int32_t a : nusc->SampleAnnotations(sample)) {
    const auto& ann = nusc->sample_annotations()[a];
    const auto box = bevel::nuscenes::BoxToEgo(bevel::nuscenes::GlobalBox(ann), ego);
    const bool car = nusc->CategoryNameOf(ann) == "vehicle.car";
    k.boxes.push_back({box.center_m.x(), box.center_m.y(), box.size_wlh_m[1], box.size_wlh_m[0],
                       box.yaw_rad(), car ? 0.2 : 0.9, car ? 1.0 : 0.5, car ? 0.3 : 0.1});
    if (car) k.cars.push_back(box);
  }
  // Noisy boxes as the model sees them: the line of sight from this keyframe's ego origin.
  bevel::estimation::NoiseConfig noise_config;
  BEVEL_RETURN_IF_ERROR(bevel::estimation::ResolveNoiseConfig(&noise_config));
  const bevel::estimation::BoxNoise noise(noise_config);
  bevel::estimation::NoiseRng rng(absl::GetFlag(FLAGS_noise_seed));
  for (const auto& box : k.cars) {
    const bevel::estimation::BoxState truth{box.center_m.x(),  box.center_m.y(),  box.center_m.z(),
                                            box.size_wlh_m[1], box.size_wlh_m[0], box.size_wlh_m[2],
                                            box.yaw_rad()};
    const auto n = noise.Perturb(truth, Eigen::Vector2d::Zero(), rng);
    k.noisy_cars.push_back(n);
    k.boxes.push_back({n.x, n.y, n.l, n.w, n.yaw, 1.0, 0.2, 0.8});
  }
  k.title = absl::StrCat(nusc->scenes()[nusc->samples()[sample].scene].name, " sample ",
                         nusc->samples()[sample].token.ToString());
  return k;
}

// Crops of the nearest cars, as PNGs crop<i>.png; returns how many.
absl::StatusOr<int> WriteCrops(const BevConfig& config, const Keyframe& kf,
                               const std::string& out) {
  std::vector<size_t> order(kf.cars.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) {
    return std::hypot(kf.cars[a].center_m.x(), kf.cars[a].center_m.y()) <
           std::hypot(kf.cars[b].center_m.x(), kf.cars[b].center_m.y());
  });
  bevel::bev::CropConfig crop;
  BEVEL_RETURN_IF_ERROR(bevel::bev::ResolveCropConfig(&crop));
  bevel::bev::BevRasterizer crop_rasterizer(bevel::bev::CropGridConfig(config, crop));
  int written = 0;
  for (size_t k = 0; k < order.size() && written < absl::GetFlag(FLAGS_crops); ++k) {
    BevImage crop_image;
    const auto& box = kf.cars[order[k]];
    const auto& n = kf.noisy_cars[order[k]];
    crop_rasterizer.RasterizeCrop(kf.crop_cloud.xyzi.data(), kf.crop_cloud.size(), 4, n.x, n.y,
                                  n.yaw, &crop_image);
    const double c = std::cos(n.yaw), sn = std::sin(n.yaw);
    const double dx = box.center_m.x() - n.x, dy = box.center_m.y() - n.y;
    const std::vector<DrawnBox> own = {{c * dx + sn * dy, -sn * dx + c * dy, box.size_wlh_m[1],
                                        box.size_wlh_m[0], box.yaw_rad() - n.yaw, 0.2, 1.0, 0.3},
                                       {0, 0, n.l, n.w, 0, 1.0, 0.2, 0.8}};
    BEVEL_RETURN_IF_ERROR(bevel::bev::WriteChannelPng(
        crop_image, 2, crop.size_cells() * crop.cell_size_m(), crop.cell_size_m(), 6, own,
        absl::StrFormat("car %.1f m: max z; noisy box magenta, truth green",
                        std::hypot(box.center_m.x(), box.center_m.y())),
        absl::StrCat(out, "/crop", written, ".png")));
    ++written;
  }
  return written;
}

absl::Status Run() {
  BEVEL_ASSIGN_OR_RETURN(const BevConfig config, Config());
  const std::string out = bevel::ResolveUserPath(absl::GetFlag(FLAGS_out_dir));
  BEVEL_RETURN_IF_ERROR(bevel::MakeDirectories(out));
  BEVEL_ASSIGN_OR_RETURN(const std::vector<int> channels, Channels(config));
  BEVEL_ASSIGN_OR_RETURN(const Keyframe k,
                         absl::GetFlag(FLAGS_pcd).empty() ? FromDataset(config) : FromPcd());
  bevel::bev::BevRasterizer rasterizer(config);
  BevImage image;
  rasterizer.Rasterize(k.cloud.xyzi.data(), k.cloud.size(), 4, &image);
  BEVEL_RETURN_IF_ERROR(bevel::WriteNpyFloat32(absl::StrCat(out, "/bev.npy"), image.data,
                                               {image.channels, image.rows, image.cols}));
  for (int ch : channels) {
    BEVEL_RETURN_IF_ERROR(bevel::bev::WriteChannelPng(
        image, ch, config.extent_m(), config.cell_size_m(), 2, k.boxes,
        absl::StrCat(k.title, ": ", bevel::bev::ChannelName(config, ch),
                     k.boxes.empty() ? "" : "; boxes: green car, orange other, magenta noisy car"),
        absl::StrCat(out, "/bev_channel", ch, ".png")));
  }
  BEVEL_ASSIGN_OR_RETURN(const int written, WriteCrops(config, k, out));
  std::printf("wrote %s: bev.npy (%d x %d x %d), %zu channel PNGs, %d crops\n", out.c_str(),
              image.channels, image.rows, image.cols, channels.size(), written);
  return absl::OkStatus();
}

}  // namespace

int main(int argc, char** argv) {
  bevel::InitProgram(argc, argv,
                     "Writes a keyframe's BEV tensor (bev.npy) and PNGs of its channels and of "
                     "crops around its cars.\nUsage: render_bev (--dataroot=D [--sample=T] | "
                     "--pcd=F [--sensor_to_ego=M]) [--out_dir=DIR] [--channels=0,2]");
  return bevel::ExitWith(Run());
}
