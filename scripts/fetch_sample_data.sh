#!/usr/bin/env bash
# The real sample data the tests read (docs/install.md, "Sample data for the tests").
#
#   scripts/fetch_sample_data.sh [DIR]           download each file from its public source, check its sha256
#   scripts/fetch_sample_data.sh --verify [DIR]  only check DIR's files against the list below (no network)
#
# DIR defaults to where the tests look: $MS_SHARED_DATA, else shared/data beside the clone.
# Files already there with the right checksum are kept. One line per file; exit 1 when any
# file is missing or differs, naming it. The data is never copied into the repository:
# several licences are non-commercial.
set -euo pipefail
clone=$(cd "$(dirname "$0")/.." && pwd)

usage() {
  echo "usage: scripts/fetch_sample_data.sh [--verify] [DIR]" >&2
  exit 2
}
verify_only=0
if [ "${1:-}" = --verify ]; then
  verify_only=1
  shift
fi
case "${1:-}" in -*) usage ;; esac
[ $# -le 1 ] || usage
dir=${1:-${MS_SHARED_DATA:-$clone/../shared/data}}

# path in DIR | sha256 | GitHub repository | commit | path in the repository | licence |
# how to get it, for a file with no URL of its own (no repository).
files() {
  cat <<'EOF'
amass/support_data/github_data/amass_sample.npz|b7bd737171d3ac9c7b5e6423db0aec40fe532a4dd0004deeb566f246ee8eddf6|nghorbani/amass|51023add0bf948d61d5c4f290abd712e1a9510b0|support_data/github_data/amass_sample.npz|AMASS licence: non-commercial scientific research only|
clip/clip/bpe_simple_vocab_16e6.txt.gz|924691ac288e54409236115652ad4aa250f48203de50a9e4722a6ecd48d6804a|openai/CLIP|d05afc436d78f1c48dc0dbf8e5980a9d471f35f6|clip/bpe_simple_vocab_16e6.txt.gz|MIT|
humanml3d/HumanML3D/Mean.npy|26e136555dab04c94a129d446c26e6b9939cbf045fbf77bcf5462c1fb5a2001c|EricGuo5513/HumanML3D|9176e8fb446b71c7d2a725eb5cf6fec1ae3b3c23|HumanML3D/Mean.npy|MIT (repository); statistics of AMASS-derived motion|
humanml3d/HumanML3D/Std.npy|6565a65ed9b31e23c328829a309e1c482be8b85fd23b43d65451a9b19a917f40|EricGuo5513/HumanML3D|9176e8fb446b71c7d2a725eb5cf6fec1ae3b3c23|HumanML3D/Std.npy|MIT (repository); statistics of AMASS-derived motion|
humanml3d/HumanML3D/new_joint_vecs/012314.npy|6e6fc0204ea9e48abdf94f84e8be22b19a1f1e955c7b98e025b1d702f6fe96a0|EricGuo5513/HumanML3D|9176e8fb446b71c7d2a725eb5cf6fec1ae3b3c23|HumanML3D/new_joint_vecs/012314.npy|MIT (repository); motion from AMASS: non-commercial research only|
humanml3d/HumanML3D/new_joints/012314.npy|739df5e2e025d21ae5ce01ea7e0a8d3038448a46e88865d95a638e6242ee8b6b|EricGuo5513/HumanML3D|9176e8fb446b71c7d2a725eb5cf6fec1ae3b3c23|HumanML3D/new_joints/012314.npy|MIT (repository); motion from AMASS: non-commercial research only|
humanml3d/index.csv|80226910d7259655ab5f411fd807b7651037341b4806fde025946a74d62b1065|EricGuo5513/HumanML3D|9176e8fb446b71c7d2a725eb5cf6fec1ae3b3c23|index.csv|MIT|
humanml3d_ericguoict/HumanML3D/new_joint_vecs/000000.npy|3e915da6ff5f8bc4ce26474823048e0cab9734184504618f750598f32f770d3a|EricGuoICT/HumanML3D|fa7bcfcbe784858c63652c6d7b44ebd20990401b|HumanML3D/new_joint_vecs/000000.npy|no LICENSE file (HumanML3D's content, MIT); motion from AMASS: non-commercial research only|
humanml3d_ericguoict/HumanML3D/new_joints/000000.npy|97eef85b5ede8aef0bf953df885bb4a967146d5fdb0091dad1ba49fcd326dcc4|EricGuoICT/HumanML3D|fa7bcfcbe784858c63652c6d7b44ebd20990401b|HumanML3D/new_joints/000000.npy|no LICENSE file (HumanML3D's content, MIT); motion from AMASS: non-commercial research only|
humanml3d_ericguoict/HumanML3D/texts/000000.txt|a6b518bbdcbf3df09c52f70928b2c89d95ceb705094e9a899d6d882a269d18e9|EricGuoICT/HumanML3D|fa7bcfcbe784858c63652c6d7b44ebd20990401b|HumanML3D/texts/000000.txt|no LICENSE file (HumanML3D's content, MIT)|
humanml3d_mikittt/joints/000021.npy|c6d456ffaab1afe2086d46c181c9b7bb9908f32bf249a193b597b8fdea72e4e7|mikittt/HumanML3D|9c2d7fdbe7efc21198685fb76568d2a089ea13bc|joints/000021.npy|MIT (repository); motion from AMASS: non-commercial research only|
mdm/dataset/t2m_mean.npy|0bdb5ba69a3a9e34d71990db15bc535ebc024c8d95ddb5574196f96058faa7d3|GuyTevet/motion-diffusion-model|d4fd88c86d9210b85323783a73acb9b794d73e44|dataset/t2m_mean.npy|MIT|
mdm/dataset/t2m_std.npy|6a5f7d60301c9465972fc225f8ad0ee8f957e7720431189123eb6d15873a9557|GuyTevet/motion-diffusion-model|d4fd88c86d9210b85323783a73acb9b794d73e44|dataset/t2m_std.npy|MIT|
priormdm_babel_teach/data_loaders/babel-teach/val.json|ae15ab68d1a96b806a4a3056a52088d2652b07acb76d25d51e5909a1b5b4b3eb|RalphHan/priorMDM|59bd2963b479249127593020930eedde02484be8|data_loaders/babel-teach/val.json|MIT (repository); BABEL annotations: non-commercial research only|
t2m_glove/glove/our_vab_idx.pkl|d85dce83d2c27a92bb94bb51dc1f55a04fcaa328c359d23eccf648e296c16493|EricGuo5513/text-to-motion|72df96ec453edea2fbe9603b1d58a955eaf71636|glove/our_vab_idx.pkl|MIT|
t2m_glove/glove/our_vab_words.pkl|fac88da1be6f00d36b72b88c9745c8ac35a94a7bd6ccf1fa3bab380faf8c2e0d|EricGuo5513/text-to-motion|72df96ec453edea2fbe9603b1d58a955eaf71636|glove/our_vab_words.pkl|MIT|
transcribed/humanml3d_texts/012314.txt|7e8d7ffda86a7192dbf95fb559f3b61fe71d4d4e6f6d5a132105259e4f536473||||MIT (HumanML3D's captions)|the captions of HumanML3D clip 012314, transcribed by hand from a public notes page on the HumanML3D paper; the originals are texts/012314.txt inside the archive HumanML3D/texts.zip of https://github.com/EricGuo5513/HumanML3D, which the transcription was not checked against (a copy from there may not match this sha256)
EOF
}

url_of() { echo "https://raw.githubusercontent.com/$1/$2/$3"; }

# "ok" when $1 exists with sha256 $2, else why not.
check() {
  if [ ! -f "$1" ]; then
    echo "missing"
    return
  fi
  local actual
  actual=$(sha256sum "$1" | cut -d' ' -f1)
  if [ "$actual" = "$2" ]; then echo ok; else echo "sha256 $actual, expected $2"; fi
}

if ((!verify_only)); then
  command -v curl > /dev/null || { echo "fetch_sample_data.sh: curl is needed (apt-get install curl)" >&2; exit 1; }
  mkdir -p "$dir"
fi
if [ ! -d "$dir" ]; then
  echo "fetch_sample_data.sh: $dir is not a directory" >&2
  exit 1
fi
dir=$(cd "$dir" && pwd)
echo "sample data in $dir"

problems=0
while IFS='|' read -r path sha256 repo commit repo_path licence how; do
  target=$dir/$path
  state=$(check "$target" "$sha256")
  if [ "$state" != ok ] && ((!verify_only)) && [ -n "$repo" ]; then
    url=$(url_of "$repo" "$commit" "$repo_path")
    mkdir -p "$(dirname "$target")"
    if curl -fsSL --retry 3 -o "$target.part" "$url" < /dev/null; then
      state=$(check "$target.part" "$sha256")
      if [ "$state" = ok ]; then mv "$target.part" "$target"; state=fetched; fi
    else
      state="download failed"
    fi
    rm -f "$target.part"
  fi
  case "$state" in
    ok | fetched) printf '%-8s %s\n' "$state" "$path" ;;
    *)
      problems=$((problems + 1))
      if [ -n "$repo" ]; then
        printf 'FAILED   %s: %s (source %s)\n' "$path" "$state" "$(url_of "$repo" "$commit" "$repo_path")"
      else
        printf 'FAILED   %s: %s; no URL to fetch it from: %s\n' "$path" "$state" "$how"
      fi
      ;;
  esac
done < <(files)

# The tests take a folder for the sample data only when it holds SOURCES.md.
if [ ! -f "$dir/SOURCES.md" ]; then
  if ((verify_only)); then
    problems=$((problems + 1))
    echo "FAILED   SOURCES.md: missing (the tests look for it; scripts/fetch_sample_data.sh writes it)"
  else
    {
      echo "# Sample data for the motionstream tests"
      echo
      echo "Written by scripts/fetch_sample_data.sh; docs/install.md describes each file."
      echo
      echo "| file | sha256 | source | licence |"
      echo "|---|---|---|---|"
      while IFS='|' read -r path sha256 repo commit repo_path licence how; do
        if [ -n "$repo" ]; then
          echo "| $path | $sha256 | $(url_of "$repo" "$commit" "$repo_path") | $licence |"
        else
          echo "| $path | $sha256 | by hand: $how | $licence |"
        fi
      done < <(files)
    } > "$dir/SOURCES.md"
    echo "wrote    SOURCES.md"
  fi
fi

if ((problems)); then
  echo "fetch_sample_data.sh: $problems file(s) missing or different in $dir (FAILED above)" >&2
  exit 1
fi
echo "fetch_sample_data.sh: every file the tests read is in $dir"
looked_at=${MS_SHARED_DATA:-$clone/../shared/data}
if [ "$dir" != "$(cd "$looked_at" 2> /dev/null && pwd)" ]; then
  echo "the tests look in $looked_at: export MS_SHARED_DATA=$dir"
fi
