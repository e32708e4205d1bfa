// Model files: framing, checksum, version and conversion between the protobuf bundle
// (proto/natmo/v1/model_bundle.proto) and the runtime Ensemble.
//
// File = "NATMOMDL" | u32 format version | u32 flags | u64 payload bytes | SHA-256 | payload.
// Writes are atomic (temp file + fsync + rename). Reads never crash on bad bytes: a
// foreign file, a newer format, a truncated or corrupt payload and inconsistent
// parameters each give a clear error.
#pragma once

#include <memory>
#include <string>

#include "core/common/status.h"
#include "core/ensemble/ensemble.h"
#include "natmo/v1/model_bundle.pb.h"

namespace natmo {

// Format versions: append only, never renumber.
enum BundleFormatVersion : uint32_t {
  kBundleFormatV1 = 1,  // natmo 0.1: NB, MoG, HMM, SLDS members with PCA and normalization
  kBundleFormatLatest = kBundleFormatV1,
};

constexpr size_t kBundleHeaderBytes = 8 + 4 + 4 + 8 + 32;

std::string SerializeBundle(const v1::ModelBundle& bundle);
Result<v1::ModelBundle> ParseBundle(std::string_view bytes, const std::string& source);

Status WriteBundleFile(const v1::ModelBundle& bundle, const std::string& path);
Result<v1::ModelBundle> ReadBundleFile(const std::string& path);

// Validates every member and builds the runtime ensemble (all or nothing).
Result<std::shared_ptr<const Ensemble>> BuildEnsemble(const v1::ModelBundle& bundle, const std::string& source);
Result<std::shared_ptr<const Ensemble>> LoadEnsembleFile(const std::string& path);

// Writes a model's parameters into the member's oneof (the trainer's side of BuildEnsemble).
void ModelToProto(const SequenceModel& model, v1::Member* out);
void PcaToProto(const Pca& pca, v1::Pca* out);
void TempoModelToProto(const TempoModel& tempo, v1::TempoModel* out);
void CoordinationModelToProto(const CoordinationModel& coordination, v1::CoordinationModel* out);

// Matrix <-> proto, row-major. FromProto checks rows*cols == data size.
void ToProto(const Eigen::MatrixXd& m, v1::Matrix* out);
Result<Eigen::MatrixXd> FromProto(const v1::Matrix& m, const std::string& what);

// Hex SHA-256 of bytes (provenance digests).
std::string Sha256Hex(std::string_view bytes);

}  // namespace natmo
