/* dcm: DCMTK and OpenJPEG behind dcm.h. The only C++ file of tetrapacs-worker.
 *
 * DESIGN
 * - A header-only read (DCM_READ_HEADER) leaves values above DCMTK's default read length on disk
 *   (lazy loading), so series assembly can scan hundreds of files cheaply and decode each one once,
 *   in sorted order, straight into the volume (series.c).
 * - DCMTK parses from FdStream (pread, exact file size) rather than its stdio stream. A classic
 *   single-frame native image is parsed only up to group 0029 and its Pixel Data found, checked,
 *   at the end of the file (locate_pixels); every other file is parsed whole.
 * - Native pixel data is checked against Rows x Columns x Frames x BitsAllocated before any value
 *   is touched: a file whose Pixel Data is shorter than its attributes say is refused (TP_EPIXEL),
 *   never read past its end.
 * - Encapsulated syntaxes: JPEG 2000 goes to OpenJPEG (strict mode, so a truncated codestream is an
 *   error rather than a partial image); everything else goes through DCMTK's registered decoders
 *   (RLE, JPEG baseline/extended/lossless, JPEG-LS) with chooseRepresentation().
 * - No exception escapes: every entry point catches and maps to TP_EINTERNAL / TP_ENOMEM. */
#include "dcm.h"

#include <dcmtk/config/osconfig.h>
#include <dcmtk/dcmdata/dctk.h>
#include <dcmtk/dcmdata/dccodec.h>
#include <dcmtk/dcmdata/dcdict.h>
#include <dcmtk/dcmdata/dcdicent.h>
#include <dcmtk/dcmdata/dcpixseq.h>
#include <dcmtk/dcmdata/dcpxitem.h>
#include <dcmtk/dcmdata/dcrledrg.h>
#include <dcmtk/dcmdata/dcuid.h>
#include <dcmtk/dcmjpeg/djdecode.h>
#include <dcmtk/dcmjpls/djdecode.h>
#include <dcmtk/oflog/oflog.h>
#include <openjpeg-2.5/openjpeg.h>

#include <cerrno>
#include <dlfcn.h>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <algorithm>
#include <atomic>
#include <memory>
#include <mutex>
#include <new>
#include <fcntl.h>
#include <strings.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>
#include <string>
#include <vector>

#include "tp_err.h"

static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "dcm.cc reads OW values as host words");

namespace {

/* The data dictionary. DCMTK's Debian build parses its 8,000-line text dictionaries at first
 * use, which costs ~40 ms per process (a quarter of converting a 50-file series). The reader only
 * needs the VRs of the attributes it reads (implicit-VR files carry no VRs) and of the sequences
 * it descends into; explicit-VR files carry their own. So unless the user points DCMDICTPATH
 * somewhere, an empty dictionary file is loaded and these entries are added. Unknown tags in
 * implicit-VR files are then read as UN, which nothing here looks at. */
struct dict_entry {
  Uint16 g, e;
  DcmEVR vr;
  const char *name;
};
const dict_entry kDict[] = {
  {0x0008, 0x0008, EVR_CS, "ImageType"}, {0x0008, 0x0016, EVR_UI, "SOPClassUID"},
  {0x0008, 0x0018, EVR_UI, "SOPInstanceUID"}, {0x0008, 0x0060, EVR_CS, "Modality"},
  {0x0008, 0x0070, EVR_LO, "Manufacturer"}, {0x0008, 0x103E, EVR_LO, "SeriesDescription"},
  {0x0020, 0x0011, EVR_IS, "SeriesNumber"},
  {0x0008, 0x2111, EVR_ST, "DerivationDescription"}, {0x0008, 0x9215, EVR_SQ, "DerivationCodeSequence"},
  {0x0018, 0x0050, EVR_DS, "SliceThickness"}, {0x0018, 0x0086, EVR_IS, "EchoNumbers"},
  {0x0018, 0x0088, EVR_DS, "SpacingBetweenSlices"}, {0x0020, 0x000D, EVR_UI, "StudyInstanceUID"},
  {0x0020, 0x000E, EVR_UI, "SeriesInstanceUID"}, {0x0020, 0x0012, EVR_IS, "AcquisitionNumber"},
  {0x0020, 0x0013, EVR_IS, "InstanceNumber"}, {0x0020, 0x0032, EVR_DS, "ImagePositionPatient"},
  {0x0020, 0x0037, EVR_DS, "ImageOrientationPatient"}, {0x0020, 0x0052, EVR_UI, "FrameOfReferenceUID"},
  {0x0020, 0x0100, EVR_IS, "TemporalPositionIdentifier"}, {0x0020, 0x9113, EVR_SQ, "PlanePositionSequence"},
  {0x0020, 0x9116, EVR_SQ, "PlaneOrientationSequence"}, {0x0028, 0x0002, EVR_US, "SamplesPerPixel"},
  {0x0028, 0x0004, EVR_CS, "PhotometricInterpretation"}, {0x0028, 0x0006, EVR_US, "PlanarConfiguration"},
  {0x0028, 0x0008, EVR_IS, "NumberOfFrames"}, {0x0028, 0x0010, EVR_US, "Rows"}, {0x0028, 0x0011, EVR_US, "Columns"},
  {0x0028, 0x0030, EVR_DS, "PixelSpacing"}, {0x0028, 0x0100, EVR_US, "BitsAllocated"},
  {0x0028, 0x0101, EVR_US, "BitsStored"}, {0x0028, 0x0102, EVR_US, "HighBit"},
  {0x0028, 0x0103, EVR_US, "PixelRepresentation"}, {0x0028, 0x1050, EVR_DS, "WindowCenter"},
  {0x0028, 0x1051, EVR_DS, "WindowWidth"}, {0x0028, 0x1052, EVR_DS, "RescaleIntercept"},
  {0x0028, 0x1053, EVR_DS, "RescaleSlope"}, {0x0028, 0x2110, EVR_CS, "LossyImageCompression"},
  {0x0028, 0x2112, EVR_DS, "LossyImageCompressionRatio"}, {0x0028, 0x2114, EVR_CS, "LossyImageCompressionMethod"},
  {0x0028, 0x9110, EVR_SQ, "PixelMeasuresSequence"}, {0x0028, 0x9145, EVR_SQ, "PixelValueTransformationSequence"},
  {0x5200, 0x9229, EVR_SQ, "SharedFunctionalGroupsSequence"}, {0x5200, 0x9230, EVR_SQ, "PerFrameFunctionalGroupsSequence"},
  {0x7FE0, 0x0010, EVR_ox, "PixelData"}, {0xFFFE, 0xE000, EVR_na, "Item"},
  {0xFFFE, 0xE00D, EVR_na, "ItemDelimitationItem"}, {0xFFFE, 0xE0DD, EVR_na, "SequenceDelimitationItem"},
};

void init_dictionary()
{
  if (getenv("DCMDICTPATH")) return; /* the user's choice */
  /* a path that does not exist: DCMTK then starts with an empty dictionary (an empty file would do
   * too, but its parser reads an uninitialised buffer on one) */
  setenv("DCMDICTPATH", "/nonexistent/tetrapacs-builtin-dictionary", 1);
  DcmDataDictionary &d = dcmDataDict.wrlock();
  for (const dict_entry &x : kDict)
    if (!d.findEntry(DcmTagKey(x.g, x.e), nullptr))
      d.addEntry(new DcmDictEntry(x.g, x.e, DcmVR(x.vr), x.name, 1, -1, "DICOM", OFFalse, nullptr));
  /* private creators (odd group, elements 0010-00FF) are LO, as in dicom.dic */
  DcmDictEntry *pc = new DcmDictEntry(0x0009, 0x0010, 0xFFFF, 0x00FF, DcmVR(EVR_LO), "PrivateCreator", 1, 1, "DICOM", OFFalse, nullptr);
  pc->setGroupRangeRestriction(DcmDictRange_Odd);
  d.addEntry(pc);
  dcmDataDict.wrunlock();
}

void init_codecs()
{
  static std::once_flag once;
  std::call_once(once, [] {
    OFLog::configure(OFLogger::OFF_LOG_LEVEL); /* DCMTK would print warnings on stderr */
    init_dictionary();
    DcmRLEDecoderRegistration::registerCodecs();
    atexit([] { DcmRLEDecoderRegistration::cleanup(); }); /* valgrind would call it a leak */
  });
}

/* DCMTK's JPEG and JPEG-LS decoders live in their own libraries (libdcmjpeg with libdcmimgle and
 * three IJG builds, libdcmjpls with CharLS): mapping and relocating them costs ~2 MB of resident
 * memory at every start, for series that in practice are native, RLE or JPEG 2000. So they are
 * not linked but loaded, on the first file that needs them, and their registration functions
 * looked up by their C++ names (the types come from the headers; DCMTK 3.6.7's SONAME 17). */
#define DCMTK_SO ".so.17"
struct dyn_codecs {
  int rc = 0;
  std::string why;
  void (*dj_cleanup)() = nullptr, (*jls_cleanup)() = nullptr;
};

dyn_codecs &load_dcmtk_codecs()
{
  static dyn_codecs d;
  static std::once_flag once;
  std::call_once(once, [] {
    void *jpeg = dlopen("libdcmjpeg" DCMTK_SO, RTLD_NOW | RTLD_GLOBAL);
    void *jls = dlopen("libdcmjpls" DCMTK_SO, RTLD_NOW | RTLD_GLOBAL);
    auto dj_reg = jpeg ? (decltype(&DJDecoderRegistration::registerCodecs))dlsym(
                             jpeg, "_ZN21DJDecoderRegistration14registerCodecsE35E_DecompressionColorSpaceConversion13E_UIDCreation21E_PlanarConfigurationbbb")
                       : nullptr;
    auto jls_reg = jls ? (decltype(&DJLSDecoderRegistration::registerCodecs))dlsym(
                             jls, "_ZN23DJLSDecoderRegistration14registerCodecsE15JLS_UIDCreation23JLS_PlanarConfigurationbb")
                       : nullptr;
    d.dj_cleanup = jpeg ? (void (*)())dlsym(jpeg, "_ZN21DJDecoderRegistration7cleanupEv") : nullptr;
    d.jls_cleanup = jls ? (void (*)())dlsym(jls, "_ZN23DJLSDecoderRegistration7cleanupEv") : nullptr;
    if (!dj_reg || !jls_reg || !d.dj_cleanup || !d.jls_cleanup) {
      const char *e = dlerror();
      d.rc = TP_ETSYNTAX;
      d.why = std::string("DCMTK's JPEG / JPEG-LS decoders cannot be loaded (libdcmjpeg" DCMTK_SO ", libdcmjpls" DCMTK_SO "): ") +
              (e ? e : "registration function not found");
      return;
    }
    dj_reg(EDC_photometricInterpretation, EUC_default, EPC_default, OFFalse, OFFalse, OFFalse);
    jls_reg(EJLSUC_default, EJLSPC_restore, OFFalse, OFFalse);
    atexit([] {
      d.jls_cleanup();
      d.dj_cleanup();
    });
  });
  return d;
}

void copy_str(char *dst, size_t n, const OFString &s)
{
  size_t k = s.length() < n - 1 ? s.length() : n - 1;
  memcpy(dst, s.c_str(), k);
  dst[k] = 0;
  /* strip trailing blanks DICOM pads with */
  while (k && (dst[k - 1] == ' ' || dst[k - 1] == '\0')) dst[--k] = 0;
}

/* DcmItem::remove(DcmObject *) and DCMTK's searches walk an item's list from the first element;
 * the item's own list, reached through the usual pointer-to-protected-member idiom, is walked
 * once instead (prune, Lookup). */
struct item_access : DcmItem {
  static DcmList *list(DcmItem *it) { return it->*(&item_access::elementList); }
};

/* Where the attribute getters find an element: DCMTK's search of an item (sequence items), or,
 * for the pruned top level that read_attributes asks ~40 times, a sorted index of it built in
 * one pass (DCMTK's findAndGet* walked the list from its start each time: a sixteenth of reading
 * a small file). Same element, same value conversion (the getters below call the element's own
 * get*, as findAndGet* does). */
class Lookup {
public:
  Lookup(DcmItem *it) : it_(it) {} /* implicit: a sequence item is searched by DCMTK */
  void index()
  {
    v_.clear();
    DcmList *l = item_access::list(it_);
    for (DcmObject *o = l->empty() ? nullptr : l->seek(ELP_first); o; o = l->seek(ELP_next))
      v_.emplace_back(key(o->getTag()), OFstatic_cast(DcmElement *, o)); /* items hold elements only */
    std::stable_sort(v_.begin(), v_.end(), [](const entry &a, const entry &b) { return a.first < b.first; });
    indexed_ = true;
  }
  DcmElement *find(const DcmTagKey &tag) const
  {
    if (!indexed_) {
      DcmElement *e = nullptr;
      return it_->findAndGetElement(tag, e).good() ? e : nullptr;
    }
    auto p = std::lower_bound(v_.begin(), v_.end(), key(tag), [](const entry &a, Uint32 k) { return a.first < k; });
    return p != v_.end() && p->first == key(tag) ? p->second : nullptr; /* the first, as DCMTK's search */
  }

private:
  using entry = std::pair<Uint32, DcmElement *>;
  static Uint32 key(const DcmTagKey &t) { return ((Uint32)t.getGroup() << 16) | t.getElement(); }
  DcmItem *it_;
  std::vector<entry> v_;
  bool indexed_ = false;
};

void get_str(const Lookup &L, const DcmTagKey &tag, char *dst, size_t n)
{
  OFString s;
  dst[0] = 0;
  DcmElement *e = L.find(tag);
  if (e && e->getOFStringArray(s).good()) copy_str(dst, n, s);
}

int get_int(const Lookup &L, const DcmTagKey &tag, int dflt)
{
  Sint32 v;
  DcmElement *e = L.find(tag);
  if (e && e->getSint32(v).good()) return (int)v;
  return dflt;
}

int get_u16(const Lookup &L, const DcmTagKey &tag, int dflt)
{
  Uint16 v;
  DcmElement *e = L.find(tag);
  if (e && e->getUint16(v).good()) return (int)v;
  return dflt;
}

/* n doubles of a multi-valued DS; 1 when all present and finite. */
int get_doubles(const Lookup &L, const DcmTagKey &tag, double *v, int n)
{
  DcmElement *e = L.find(tag);
  if (!e) return 0;
  for (int k = 0; k < n; k++) {
    Float64 d;
    if (e->getFloat64(d, (unsigned long)k).bad() || !std::isfinite(d)) return 0;
    v[k] = d;
  }
  return 1;
}

DcmItem *seq_item(DcmItem *it, const DcmTagKey &seq, int idx)
{
  DcmItem *out = nullptr;
  if (!it || it->findAndGetSequenceItem(seq, out, idx).bad()) return nullptr;
  return out;
}

/* Philips MR stores besides the Rescale (the display values) a private ScaleSlope SS in
 * (2005,100E) of the block "Philips MR Imaging DD 001" (at (2005,0010), where Philips puts it):
 * the scanner's floating-point value is (stored x RS + RI) / (RS x SS), which dcm2niix writes by
 * default. Recorded here; series.c chooses. Explicit-VR files carry it as FL; implicit-VR files
 * (the tag is in no dictionary here) as 4 bytes of unknown VR, little endian. */
void philips_scale(const Lookup &top, struct dcm_file *f)
{
  f->philips_scale_slope = 0;
  get_str(top, DCM_Manufacturer, f->manufacturer, sizeof f->manufacturer);
  if (strncasecmp(f->manufacturer, "philips", 7)) return;
  char creator[68];
  get_str(top, DcmTagKey(0x2005, 0x0010), creator, sizeof creator);
  if (strcasecmp(creator, "Philips MR Imaging DD 001")) return;
  DcmElement *e = top.find(DcmTagKey(0x2005, 0x100E));
  if (!e) return;
  double v = 0;
  Float32 f32;
  Float64 f64;
  Uint8 *b = nullptr;
  if (e->getVR() == EVR_FL && e->getFloat32(f32).good()) v = f32;
  else if ((e->getVR() == EVR_UN || e->getVR() == EVR_UNKNOWN || e->getVR() == EVR_OB) && e->getLength() == 4 &&
           e->getUint8Array(b).good() && b) {
    memcpy(&f32, b, 4); /* little endian: implicit VR little endian is the only implicit syntax */
    v = f32;
  } else if (e->getFloat64(f64).good()) v = f64;
  if (std::isfinite(v) && v > 0) f->philips_scale_slope = v;
}

/* Geometry and rescale from an enhanced multi-frame functional group item (shared or per frame). */
void functional_group(DcmItem *g, struct dcm_file *f)
{
  if (!g) return;
  if (DcmItem *po = seq_item(g, DCM_PlaneOrientationSequence, 0))
    if (get_doubles(po, DCM_ImageOrientationPatient, f->iop, 6)) f->has_iop = 1;
  if (DcmItem *pm = seq_item(g, DCM_PixelMeasuresSequence, 0)) {
    if (get_doubles(pm, DCM_PixelSpacing, f->pixel_spacing, 2)) f->has_spacing = 1;
    double d;
    if (get_doubles(pm, DCM_SliceThickness, &d, 1)) f->slice_thickness = d;
    if (get_doubles(pm, DCM_SpacingBetweenSlices, &d, 1)) f->spacing_between = d;
  }
  if (DcmItem *pv = seq_item(g, DCM_PixelValueTransformationSequence, 0)) {
    double s, i;
    if (get_doubles(pv, DCM_RescaleSlope, &s, 1) && get_doubles(pv, DCM_RescaleIntercept, &i, 1)) {
      f->has_rescale = 1;
      f->slope = s;
      f->intercept = i;
    }
  }
}

/* Siemens CSA header (0029,1010), "SV10" layout: 16-byte preamble, then per tag a 64-byte name,
 * vm, vr[4], syngodt, nitems, xx (84 bytes), then nitems items of 4 int32 (xx[1] = length)
 * followed by the value padded to 4 bytes. Only SliceNormalVector is looked up. Every length is
 * bounds-checked: this is vendor data from an untrusted file. */
void csa_normal(DcmItem *ds, struct dcm_file *f)
{
  DcmElement *e = nullptr;
  if (ds->findAndGetElement(DcmTagKey(0x0029, 0x1010), e).bad() || !e) return;
  Uint8 *p = nullptr;
  if (e->getUint8Array(p).bad() || !p) return;
  size_t n = e->getLength(), off = 16;
  if (n < 16 || memcmp(p, "SV10", 4) != 0) return;
  uint32_t ntags;
  memcpy(&ntags, p + 8, 4);
  if (ntags > 1000) return;
  for (uint32_t t = 0; t < ntags; t++) {
    if (off + 84 > n) return;
    char name[65];
    memcpy(name, p + off, 64);
    name[64] = 0;
    int32_t nitems;
    memcpy(&nitems, p + off + 76, 4);
    off += 84;
    if (nitems < 0 || nitems > 10000) return;
    double vals[3];
    int nv = 0;
    for (int32_t k = 0; k < nitems; k++) {
      if (off + 16 > n) return;
      int32_t len;
      memcpy(&len, p + off + 4, 4);
      off += 16;
      if (len < 0 || (size_t)len > n - off) return;
      if (!strcmp(name, "SliceNormalVector") && k < 3 && len > 0) {
        std::string s((const char *)p + off, (size_t)len);
        char *end = nullptr;
        double v = strtod(s.c_str(), &end);
        if (end != s.c_str() && std::isfinite(v)) vals[nv++] = v;
      }
      off += ((size_t)len + 3) & ~(size_t)3;
      if (off > n) return;
    }
    if (!strcmp(name, "SliceNormalVector")) {
      if (nv == 3) {
        memcpy(f->csa_normal, vals, sizeof vals);
        f->has_csa_normal = 1;
      }
      return;
    }
  }
}

int read_attributes(DcmDataset *ds, struct dcm_file *f, bool pixels_located, char *err, size_t errlen)
{
  Lookup top(ds);
  top.index();
  get_str(top, DCM_SOPInstanceUID, f->sop_uid, sizeof f->sop_uid);
  get_str(top, DCM_SeriesInstanceUID, f->series_uid, sizeof f->series_uid);
  get_str(top, DCM_StudyInstanceUID, f->study_uid, sizeof f->study_uid);
  get_str(top, DCM_FrameOfReferenceUID, f->for_uid, sizeof f->for_uid);
  get_str(top, DCM_Modality, f->modality, sizeof f->modality);
  get_str(top, DCM_SeriesDescription, f->series_description, sizeof f->series_description);
  get_str(top, DCM_ImageType, f->image_type, sizeof f->image_type);
  get_str(top, DCM_PhotometricInterpretation, f->photometric, sizeof f->photometric);
  DcmXfer xf(ds->getOriginalXfer());
  snprintf(f->tsuid, sizeof f->tsuid, "%s", xf.getXferID());

  f->rows = get_u16(top, DCM_Rows, 0);
  f->cols = get_u16(top, DCM_Columns, 0);
  f->frames = get_int(top, DCM_NumberOfFrames, 1);
  int spp = get_u16(top, DCM_SamplesPerPixel, 1);
  f->bits_alloc = get_u16(top, DCM_BitsAllocated, 0);
  f->bits_stored = get_u16(top, DCM_BitsStored, f->bits_alloc);
  f->high_bit = get_u16(top, DCM_HighBit, f->bits_stored - 1);
  f->pixel_rep = get_u16(top, DCM_PixelRepresentation, 0);

  f->has_ipp = get_doubles(top, DCM_ImagePositionPatient, f->ipp, 3);
  f->has_iop = get_doubles(top, DCM_ImageOrientationPatient, f->iop, 6);
  f->has_spacing = get_doubles(top, DCM_PixelSpacing, f->pixel_spacing, 2);
  double d;
  f->slice_thickness = get_doubles(top, DCM_SliceThickness, &d, 1) ? d : 0;
  f->spacing_between = get_doubles(top, DCM_SpacingBetweenSlices, &d, 1) ? d : 0;
  double s = 1, i = 0;
  f->slope = 1;
  f->intercept = 0;
  if (get_doubles(top, DCM_RescaleSlope, &s, 1) && get_doubles(top, DCM_RescaleIntercept, &i, 1)) {
    f->has_rescale = 1;
    f->slope = s;
    f->intercept = i;
  }
  philips_scale(top, f);
  double wc, ww;
  if (get_doubles(top, DCM_WindowCenter, &wc, 1) && get_doubles(top, DCM_WindowWidth, &ww, 1) && ww > 0) {
    f->has_window = 1;
    f->window_center = wc;
    f->window_width = ww;
  }
  f->instance_number = get_int(top, DCM_InstanceNumber, DCM_NONE);
  f->series_number = get_int(top, DCM_SeriesNumber, DCM_NONE);
  f->echo_number = get_int(top, DCM_EchoNumbers, DCM_NONE);
  f->acquisition_number = get_int(top, DCM_AcquisitionNumber, DCM_NONE);
  f->temporal_position = get_int(top, DCM_TemporalPositionIdentifier, DCM_NONE);

  /* Enhanced multi-frame: shared groups, then per-frame positions. */
  functional_group(seq_item(ds, DCM_SharedFunctionalGroupsSequence, 0), f);
  if (f->frames > 1) {
    DcmItem *pf0 = seq_item(ds, DCM_PerFrameFunctionalGroupsSequence, 0);
    if (pf0) {
      functional_group(pf0, f); /* orientation/spacing when only given per frame */
      f->frame_ipp = (double *)calloc((size_t)f->frames * 3, sizeof(double));
      if (!f->frame_ipp) return tp_fail(err, errlen, TP_ENOMEM, "out of memory");
      int ok = 1;
      for (int k = 0; k < f->frames; k++) {
        DcmItem *fg = seq_item(ds, DCM_PerFrameFunctionalGroupsSequence, k);
        DcmItem *pp = seq_item(fg, DCM_PlanePositionSequence, 0);
        ok = ok && pp && get_doubles(pp, DCM_ImagePositionPatient, f->frame_ipp + 3 * k, 3);
        /* a frame in another orientation cannot share the volume's grid */
        double iop[6];
        DcmItem *po = seq_item(fg, DCM_PlaneOrientationSequence, 0);
        if (po && get_doubles(po, DCM_ImageOrientationPatient, iop, 6))
          for (int c = 0; c < 6; c++)
            if (fabs(iop[c] - f->iop[c]) > 1e-3)
              return tp_fail(err, errlen, TP_ESERIES, "frame %d of this multi-frame file has another orientation", k + 1);
        /* per-frame Rescale (e.g. enhanced MR): applied frame by frame, never the first frame's for all */
        DcmItem *pv = seq_item(fg, DCM_PixelValueTransformationSequence, 0);
        double sl, in;
        if (pv && get_doubles(pv, DCM_RescaleSlope, &sl, 1) && get_doubles(pv, DCM_RescaleIntercept, &in, 1)) {
          if (!f->frame_slope) {
            f->frame_slope = (double *)malloc((size_t)f->frames * sizeof(double));
            f->frame_intercept = (double *)malloc((size_t)f->frames * sizeof(double));
            if (!f->frame_slope || !f->frame_intercept) return tp_fail(err, errlen, TP_ENOMEM, "out of memory");
            for (int q = 0; q < f->frames; q++) { f->frame_slope[q] = f->slope; f->frame_intercept[q] = f->intercept; }
          }
          if (!(sl != 0) || !std::isfinite(sl)) return tp_fail(err, errlen, TP_EPIXEL, "frame %d: RescaleSlope is zero", k + 1);
          f->frame_slope[k] = sl;
          f->frame_intercept[k] = in;
        }
      }
      if (f->frame_slope) f->has_rescale = 1;
      if (ok) {
        memcpy(f->ipp, f->frame_ipp, 3 * sizeof(double));
        f->has_ipp = 1;
      } else {
        free(f->frame_ipp);
        f->frame_ipp = nullptr;
      }
    }
  }

  if (strstr(f->image_type, "MOSAIC")) {
    char creator[68];
    get_str(top, DcmTagKey(0x0019, 0x0010), creator, sizeof creator);
    DcmElement *e = nullptr;
    if (!strcmp(creator, "SIEMENS MR HEADER") &&
        ds->findAndGetElement(DcmTagKey(0x0019, 0x100A), e).good() && e) {
      Uint16 v = 0;
      Uint8 *b = nullptr;
      if (e->getVR() == EVR_US && e->getUint16(v).good()) f->mosaic_slices = v;
      else if (e->getLength() == 2 && e->getUint8Array(b).good() && b) f->mosaic_slices = b[0] | (b[1] << 8);
    }
    csa_normal(ds, f);
  }

  /* Validation of what the pixel path relies on. */
  if (!pixels_located && !ds->tagExists(DCM_PixelData))
    return tp_fail(err, errlen, TP_EMISSING, "no Pixel Data (7FE0,0010)");
  if (f->rows <= 0 || f->cols <= 0 || f->bits_alloc == 0)
    return tp_fail(err, errlen, TP_EMISSING, "Rows, Columns or BitsAllocated missing or zero");
  if (f->frames < 1 || f->frames > 65535)
    return tp_fail(err, errlen, TP_EPIXEL, "NumberOfFrames %d out of range", f->frames);
  if (spp != 1)
    return tp_fail(err, errlen, TP_ENOTSUP, "SamplesPerPixel %d: only grayscale images are supported", spp);
  if (f->photometric[0] == 0) snprintf(f->photometric, sizeof f->photometric, "MONOCHROME2");
  if (strcmp(f->photometric, "MONOCHROME1") && strcmp(f->photometric, "MONOCHROME2"))
    return tp_fail(err, errlen, TP_ENOTSUP, "PhotometricInterpretation %s: only MONOCHROME1/2 supported", f->photometric);
  if (f->bits_alloc != 8 && f->bits_alloc != 16 && f->bits_alloc != 32)
    return tp_fail(err, errlen, TP_ENOTSUP, "BitsAllocated %d not supported (8, 16, 32)", f->bits_alloc);
  if (f->bits_stored < 1 || f->bits_stored > f->bits_alloc || f->high_bit >= f->bits_alloc ||
      f->high_bit < f->bits_stored - 1)
    return tp_fail(err, errlen, TP_EPIXEL, "BitsStored %d / HighBit %d inconsistent with BitsAllocated %d",
                f->bits_stored, f->high_bit, f->bits_alloc);
  if (f->pixel_rep != 0 && f->pixel_rep != 1)
    return tp_fail(err, errlen, TP_EPIXEL, "PixelRepresentation %d invalid", f->pixel_rep);
  if (!(f->slope != 0) || !std::isfinite(f->slope))
    return tp_fail(err, errlen, TP_EPIXEL, "RescaleSlope is zero");
  return 0;
}

size_t frame_values(const struct dcm_file *f) { return (size_t)f->rows * (size_t)f->cols; }

/* Raw sample -> stored value (mask to BitsStored at HighBit, sign-extend). */
struct normaliser {
  int shift;
  uint32_t mask;
  uint32_t sign;
  int pixrep;
  explicit normaliser(const struct dcm_file *f)
  {
    shift = f->high_bit + 1 - f->bits_stored;
    mask = f->bits_stored >= 32 ? 0xffffffffu : ((1u << f->bits_stored) - 1u);
    sign = 1u << (f->bits_stored - 1);
    pixrep = f->pixel_rep;
  }
  int32_t operator()(uint32_t raw) const
  {
    uint32_t v = (raw >> shift) & mask;
    if (pixrep && (v & sign)) v |= ~mask;
    return (int32_t)v;
  }
};

int alloc_pixels(struct dcm_file *f, char *err, size_t errlen)
{
  size_t n = frame_values(f) * (size_t)f->frames;
  f->pixels = (int32_t *)malloc(n * sizeof(int32_t));
  if (!f->pixels) return tp_fail(err, errlen, TP_ENOMEM, "out of memory for %zu pixels", n);
  return 0;
}

#if defined(__GNUC__) && !defined(__clang__)
#define HOT __attribute__((optimize("O3"))) /* GCC: vectorise this loop even at -O2 */
#else
#define HOT
#endif
HOT void widen16(const void *raw, int32_t *dst, size_t n, int is_signed)
{
  if (is_signed) {
    const int16_t *s = (const int16_t *)raw;
    for (size_t k = 0; k < n; k++) dst[k] = s[k];
  } else {
    const uint16_t *s = (const uint16_t *)raw;
    for (size_t k = 0; k < n; k++) dst[k] = s[k];
  }
}

/* Native (uncompressed) samples, little-endian as in the file (= host order), into f->pixels. */
int native_from_raw(const void *raw, struct dcm_file *f, char *err, size_t errlen)
{
  size_t n = frame_values(f) * (size_t)f->frames, bpp = (size_t)f->bits_alloc / 8;
  int rc = alloc_pixels(f, err, errlen);
  if (rc) return rc;
  normaliser norm(f);
  if (bpp == 2 && norm.shift == 0 && f->bits_stored == 16) { /* the common case, straight widening */
    widen16(raw, f->pixels, n, f->pixel_rep);
    return 0;
  }
  if (bpp == 1) {
    const uint8_t *s = (const uint8_t *)raw;
    for (size_t k = 0; k < n; k++) f->pixels[k] = norm(s[k]);
  } else if (bpp == 2) {
    const uint8_t *s = (const uint8_t *)raw;
    for (size_t k = 0; k < n; k++) {
      uint16_t v;
      memcpy(&v, s + 2 * k, 2);
      f->pixels[k] = norm(v);
    }
  } else {
    const uint8_t *s = (const uint8_t *)raw;
    for (size_t k = 0; k < n; k++) {
      uint32_t v;
      memcpy(&v, s + 4 * k, 4);
      f->pixels[k] = norm(v);
    }
  }
  return 0;
}

size_t native_bytes(const struct dcm_file *f) { return frame_values(f) * (size_t)f->frames * ((size_t)f->bits_alloc / 8); }

/* Native pixel data from an element already in the little-endian/host form. */
int take_native(DcmElement *pe, struct dcm_file *f, int check_only, char *err, size_t errlen)
{
  size_t n = frame_values(f) * (size_t)f->frames, bpp = (size_t)f->bits_alloc / 8;
  size_t have = pe->getLength();
  if (have < n * bpp)
    return tp_fail(err, errlen, TP_EPIXEL,
                "Pixel Data holds %zu bytes but Rows %d x Columns %d x Frames %d x %zu bytes need %zu",
                have, f->rows, f->cols, f->frames, bpp, n * bpp);
  if (check_only) return 0;
  const void *raw = nullptr;
  if (bpp == 1) {
    Uint8 *b = nullptr;
    if (pe->getUint8Array(b).bad() || !b) {
      Uint16 *w = nullptr; /* implicit VR files carry Pixel Data as OW even for 8-bit samples */
      if (pe->getUint16Array(w).bad() || !w) return tp_fail(err, errlen, TP_EPIXEL, "cannot read Pixel Data");
      b = (Uint8 *)w;
    }
    raw = b;
  } else if (bpp == 2) {
    Uint16 *w = nullptr;
    if (pe->getUint16Array(w).bad() || !w) {
      Uint8 *b = nullptr; /* OB holding 16-bit samples: bytes in file (little-endian) order */
      if (pe->getUint8Array(b).bad() || !b) return tp_fail(err, errlen, TP_EPIXEL, "cannot read Pixel Data");
      w = (Uint16 *)b;
    }
    raw = w;
  } else {
    Uint8 *b = nullptr;
    Uint16 *w = nullptr;
    if (pe->getUint8Array(b).good() && b) raw = b;
    else if (pe->getUint16Array(w).good() && w) raw = w;
    else return tp_fail(err, errlen, TP_EPIXEL, "cannot read Pixel Data");
  }
  /* the element may have been re-read (lazy load): check its length again */
  if (pe->getLength() < n * bpp) return tp_fail(err, errlen, TP_EPIXEL, "Pixel Data shorter than its attributes");
  return native_from_raw(raw, f, err, errlen);
}

/* ---- JPEG 2000 through OpenJPEG, from memory ---- */
struct memsrc {
  const uint8_t *p;
  size_t n, off;
};
OPJ_SIZE_T mem_read(void *buf, OPJ_SIZE_T len, void *u)
{
  memsrc *m = (memsrc *)u;
  if (m->off >= m->n) return (OPJ_SIZE_T)-1;
  size_t k = m->n - m->off < len ? m->n - m->off : len;
  memcpy(buf, m->p + m->off, k);
  m->off += k;
  return k;
}
OPJ_OFF_T mem_skip(OPJ_OFF_T len, void *u)
{
  memsrc *m = (memsrc *)u;
  if (len < 0) {
    if ((size_t)-len > m->off) return -1;
    m->off -= (size_t)-len;
    return len;
  }
  if ((size_t)len > m->n - m->off) {
    OPJ_OFF_T k = (OPJ_OFF_T)(m->n - m->off);
    m->off = m->n;
    return k ? k : -1;
  }
  m->off += (size_t)len;
  return len;
}
OPJ_BOOL mem_seek(OPJ_OFF_T pos, void *u)
{
  memsrc *m = (memsrc *)u;
  if (pos < 0 || (size_t)pos > m->n) return OPJ_FALSE;
  m->off = (size_t)pos;
  return OPJ_TRUE;
}
void opj_quiet(const char *, void *) {}
void opj_keep(const char *msg, void *u)
{
  std::string *s = (std::string *)u;
  if (s->empty()) {
    *s = msg;
    while (!s->empty() && (s->back() == '\n' || s->back() == ' ')) s->pop_back();
  }
}

std::atomic<int> g_j2k_threads{1}; /* dcm_set_j2k_threads */

int j2k_decode(const uint8_t *p, size_t n, struct dcm_file *f, int32_t *dst, char *err, size_t errlen)
{
  static const uint8_t jp2sig[12] = {0, 0, 0, 12, 'j', 'P', ' ', ' ', 13, 10, 0x87, 10};
  int jp2 = n >= 12 && !memcmp(p, jp2sig, 12);
  memsrc m = {p, n, 0};
  std::string why;
  opj_stream_t *s = opj_stream_create(OPJ_J2K_STREAM_CHUNK_SIZE, OPJ_TRUE);
  opj_codec_t *c = opj_create_decompress(jp2 ? OPJ_CODEC_JP2 : OPJ_CODEC_J2K);
  opj_image_t *img = nullptr;
  int rc = TP_EDECODE;
  if (!s || !c) {
    rc = tp_fail(err, errlen, TP_ENOMEM, "OpenJPEG: out of memory");
    goto done;
  }
  opj_stream_set_user_data(s, &m, nullptr);
  opj_stream_set_user_data_length(s, n);
  opj_stream_set_read_function(s, mem_read);
  opj_stream_set_skip_function(s, mem_skip);
  opj_stream_set_seek_function(s, mem_seek);
  opj_set_info_handler(c, opj_quiet, nullptr);
  opj_set_warning_handler(c, opj_quiet, nullptr);
  opj_set_error_handler(c, opj_keep, &why);
  {
    opj_dparameters_t prm;
    opj_set_default_decoder_parameters(&prm);
    if (!opj_setup_decoder(c, &prm)) goto bad;
  }
  opj_decoder_set_strict_mode(c, OPJ_TRUE); /* truncated codestream = error, not a partial image */
  if (g_j2k_threads > 1 && opj_has_thread_support()) opj_codec_set_threads(c, g_j2k_threads); /* code-blocks in parallel */
  if (!opj_read_header(s, c, &img) || !img) goto bad;
  if (!opj_decode(c, s, img) || !opj_end_decompress(c, s)) goto bad;
  if (img->numcomps != 1) {
    rc = tp_fail(err, errlen, TP_ENOTSUP, "JPEG 2000 with %u components: only grayscale supported", img->numcomps);
    goto done;
  }
  {
    const opj_image_comp_t *cp = &img->comps[0];
    if ((int)cp->w != f->cols || (int)cp->h != f->rows || !cp->data) {
      rc = tp_fail(err, errlen, TP_EPIXEL, "JPEG 2000 image is %ux%u but Columns x Rows say %dx%d", cp->w, cp->h,
                f->cols, f->rows);
      goto done;
    }
    if (cp->prec > 32 || (int)cp->prec > f->bits_alloc) {
      rc = tp_fail(err, errlen, TP_EPIXEL, "JPEG 2000 precision %u exceeds BitsAllocated %d", cp->prec, f->bits_alloc);
      goto done;
    }
    normaliser norm(f);
    size_t nv = frame_values(f);
    /* decoded samples are the stored values; normalise as the native path does so that a
     * signed/unsigned mismatch between codestream and PixelRepresentation reads the same bits */
    normaliser pre = norm;
    pre.shift = 0;
    for (size_t k = 0; k < nv; k++) dst[k] = pre((uint32_t)cp->data[k]);
  }
  rc = 0;
  goto done;
bad:
  rc = tp_fail(err, errlen, TP_EDECODE, "JPEG 2000 decode failed: %s", why.empty() ? "corrupt codestream" : why.c_str());
done:
  if (img) opj_image_destroy(img);
  if (c) opj_destroy_codec(c);
  if (s) opj_stream_destroy(s);
  return rc;
}

int take_j2k(DcmPixelData *pd, const DcmXfer &xf, struct dcm_file *f, char *err, size_t errlen)
{
  DcmPixelSequence *seq = nullptr;
  if (pd->getEncapsulatedRepresentation(xf.getXfer(), nullptr, seq).bad() || !seq)
    return tp_fail(err, errlen, TP_EPIXEL, "encapsulated Pixel Data missing");
  unsigned long nitems = seq->card();
  if (nitems < 2) return tp_fail(err, errlen, TP_EPIXEL, "encapsulated Pixel Data has no fragments");
  /* Group fragments into frames: one per fragment when counts match; all in one for a single
   * frame; otherwise a frame starts at each fragment opening with the SOC marker (FF 4F). */
  std::vector<std::vector<std::pair<const uint8_t *, size_t>>> frames;
  for (unsigned long k = 1; k < nitems; k++) {
    DcmPixelItem *it = nullptr;
    Uint8 *p = nullptr;
    if (seq->getItem(it, k).bad() || !it) return tp_fail(err, errlen, TP_EPIXEL, "cannot read fragment %lu", k);
    size_t len = it->getLength();
    if (len && (it->getUint8Array(p).bad() || !p)) return tp_fail(err, errlen, TP_EPIXEL, "cannot read fragment %lu", k);
    bool start;
    if ((unsigned long)f->frames == nitems - 1) start = true;
    else if (f->frames == 1) start = frames.empty();
    else start = frames.empty() || (len >= 2 && p[0] == 0xFF && p[1] == 0x4F);
    if (start) frames.emplace_back();
    frames.back().emplace_back(p, len);
  }
  if ((int)frames.size() != f->frames)
    return tp_fail(err, errlen, TP_EPIXEL, "%zu JPEG 2000 frames found, NumberOfFrames says %d", frames.size(), f->frames);
  int rc = alloc_pixels(f, err, errlen);
  if (rc) return rc;
  std::vector<uint8_t> buf;
  for (int k = 0; k < f->frames; k++) {
    const uint8_t *p;
    size_t n;
    if (frames[k].size() == 1) {
      p = frames[k][0].first;
      n = frames[k][0].second;
    } else {
      buf.clear();
      for (auto &fr : frames[k]) buf.insert(buf.end(), fr.first, fr.first + fr.second);
      p = buf.data();
      n = buf.size();
    }
    if (!p || n == 0) return tp_fail(err, errlen, TP_EPIXEL, "empty JPEG 2000 frame %d", k);
    rc = j2k_decode(p, n, f, f->pixels + (size_t)k * frame_values(f), err, errlen);
    if (rc) return rc;
  }
  return 0;
}

bool is_j2k(E_TransferSyntax x)
{
  return x == EXS_JPEG2000LosslessOnly || x == EXS_JPEG2000 || x == EXS_JPEG2000MulticomponentLosslessOnly ||
         x == EXS_JPEG2000Multicomponent;
}

int read_pixels(DcmDataset *ds, struct dcm_file *f, int decode, char *err, size_t errlen)
{
  DcmElement *pe = nullptr;
  if (ds->findAndGetElement(DCM_PixelData, pe).bad() || !pe)
    return tp_fail(err, errlen, TP_EMISSING, "no Pixel Data (7FE0,0010)");
  /* a file may give Pixel Data any VR (the fuzzer found OL): DCMTK then builds another element
   * class, so check before treating it as DcmPixelData */
  DcmPixelData *pd = pe->ident() == EVR_PixelData ? OFstatic_cast(DcmPixelData *, pe) : nullptr;
  DcmXfer xf(ds->getOriginalXfer());
  if (!pd || (pe->getVR() != EVR_OB && pe->getVR() != EVR_OW && pe->getVR() != EVR_ox && pe->getVR() != EVR_pixelItem &&
              pe->getVR() != EVR_pixelSQ))
    return tp_fail(err, errlen, TP_EPIXEL, "Pixel Data has VR %s (OB or OW expected)", DcmVR(pe->getVR()).getVRName());
  if (!xf.isEncapsulated()) return take_native(pe, f, !decode, err, errlen);
  if (!decode) return 0;
  if (is_j2k(xf.getXfer())) return take_j2k(pd, xf, f, err, errlen);
  if (xf.getXfer() != EXS_RLELossless) {
    dyn_codecs &dc = load_dcmtk_codecs();
    if (dc.rc) return tp_fail(err, errlen, dc.rc, "%s: %s", xf.getXferName(), dc.why.c_str());
  }
  if (!DcmCodecList::canChangeCoding(xf.getXfer(), EXS_LittleEndianExplicit))
    return tp_fail(err, errlen, TP_ETSYNTAX, "no decoder for transfer syntax %s (%s)", xf.getXferID(), xf.getXferName());
  OFCondition c = ds->chooseRepresentation(EXS_LittleEndianExplicit, nullptr);
  if (c.bad() || !ds->canWriteXfer(EXS_LittleEndianExplicit))
    return tp_fail(err, errlen, TP_EDECODE, "%s decode failed: %s", xf.getXferName(), c.text());
  if (ds->findAndGetElement(DCM_PixelData, pe).bad() || !pe)
    return tp_fail(err, errlen, TP_EDECODE, "decoded Pixel Data missing");
  return take_native(pe, f, 0, err, errlen);
}

/* Whether an element survives pruning: what read_attributes and the decoders look at. */
bool keep(const DcmTagKey &k)
{
  if (k.getGroup() == 0x0028 || k == DCM_PixelData) return true; /* Image Pixel (decoders read it) */
  if ((k.getGroup() == 0x0019 || k.getGroup() == 0x0029) &&
      (k.getElement() == 0x0010 || k.getElement() == 0x100A || k.getElement() == 0x1010))
    return true; /* Siemens private creator, mosaic count, CSA header */
  if (k.getGroup() == 0x2005 && (k.getElement() == 0x0010 || k.getElement() == 0x100E))
    return true; /* Philips private creator and ScaleSlope */
  const Uint16 g = k.getGroup();
  if (g != 0x0008 && g != 0x0018 && g != 0x0020 && g != 0x5200) return false; /* the groups of kDict's attributes */
  static const std::vector<Uint32> sorted = [] { /* kDict's tags, for a binary search per element */
    std::vector<Uint32> v;
    for (const dict_entry &x : kDict) v.push_back((Uint32)x.g << 16 | x.e);
    std::sort(v.begin(), v.end());
    return v;
  }();
  return std::binary_search(sorted.begin(), sorted.end(), (Uint32)g << 16 | k.getElement());
}

/* Drops every top-level element nothing here reads (private groups, patient data...). Removing
 * in file order keeps each DcmItem::remove() search short (it walks from the first element, and
 * only kept elements remain before the next one to drop); DCMTK's findAndGet* then search a list
 * of ~30 elements instead of hundreds. The Pixel Data value stays on disk (lazy). */
/* DcmItem::remove(DcmObject *) searches its list from the first element for every call (a fifth
 * of parsing a small file went there); the item's own list, reached through the usual
 * pointer-to-protected-member idiom, removes at its cursor in one pass. */

void prune(DcmDataset *ds, bool (*keep_it)(const DcmTagKey &))
{
  DcmList *l = item_access::list(ds);
  DcmObject *o = l->seek(ELP_first);
  while (o) {
    if (keep_it(o->getTag())) {
      o = l->seek(ELP_next);
      continue;
    }
    DcmObject *gone = l->remove(); /* the cursor moves to the next element */
    if (gone) gone->setParent(nullptr);
    delete gone;
    o = l->empty() ? nullptr : l->get(ELP_atpos);
  }
}

/* After the attributes are read, the decoders need only Image Pixel (group 0028) and the Pixel
 * Data: the rest goes too, so that the handles a series keeps until decoding stay small. */
bool keep_pixel(const DcmTagKey &k) { return k.getGroup() == 0x0028 || k == DCM_PixelData; }

/* ---- the file stream DCMTK parses from ----
 * DCMTK's own file stream reads through stdio and asks the FILE for its position (ftello) at
 * every read, eos() and avail(): a tenth of parsing a 25 kB file went there. This one keeps the
 * file size (fstat) and its position itself and reads through one buffer with pread(). It has
 * the file stream's semantics where the parser relies on them: avail() is exactly what is left
 * in the file, so a value longer than the rest of the file is refused (never allocated), and a
 * value above the read length stays on disk behind a factory that reopens the file at its
 * offset (lazy Pixel Data, decoded later by dcm_decode). */
/* One read buffer per thread, reused from file to file: a fresh 32 kB allocation per file made
 * malloc consolidate its free lists each time (a sixteenth of parsing a small file). */
struct read_buffer {
  unsigned char *p = nullptr;
  bool busy = false;
  ~read_buffer() { delete[] p; }
};
thread_local read_buffer tl_read_buffer;

class FdProducer : public DcmProducer {
public:
  FdProducer(int fd, bool owns) : fd_(fd), owns_(owns)
  {
    struct stat st;
    if (fd_ < 0 || fstat(fd_, &st) != 0 || !S_ISREG(st.st_mode)) status_ = EC_InvalidStream;
    else size_ = st.st_size;
  }
  ~FdProducer() override
  {
    if (owns_ && fd_ >= 0) close(fd_);
    if (own_buf_) delete[] buf_;
    else if (buf_) tl_read_buffer.busy = false;
  }
  FdProducer(const FdProducer &) = delete;
  FdProducer &operator=(const FdProducer &) = delete;
  OFBool good() const override { return status_.good(); }
  OFCondition status() const override { return status_; }
  OFBool eos() override { return !status_.good() || pos_ >= size_; }
  offile_off_t avail() override { return status_.good() && pos_ < size_ ? size_ - pos_ : 0; }
  offile_off_t read(void *out, offile_off_t n) override
  {
    if (n > 0 && pos_ >= bpos_ && bpos_ + blen_ - pos_ >= n) { /* the parser's tag, VR, length, value */
      memcpy(out, buf_ + (pos_ - bpos_), (size_t)n);
      pos_ += n;
      return n;
    }
    unsigned char *o = (unsigned char *)out;
    offile_off_t done = 0;
    while (status_.good() && done < n && pos_ < size_) {
      if (pos_ >= bpos_ && pos_ < bpos_ + blen_) { /* from the buffer */
        offile_off_t k = bpos_ + blen_ - pos_;
        if (k > n - done) k = n - done;
        memcpy(o + done, buf_ + (pos_ - bpos_), (size_t)k);
        done += k;
        pos_ += k;
        continue;
      }
      if (!buf_) take_buffer();
      offile_off_t want = size_ - pos_ < kBuf ? size_ - pos_ : kBuf;
      ssize_t r = pread(fd_, buf_, (size_t)want, pos_);
      if (r < 0 && errno == EINTR) continue;
      if (r <= 0) { /* the file shrank under us, or an I/O error: the stream ends here */
        size_ = pos_;
        blen_ = 0;
        if (r < 0) status_ = EC_InvalidStream;
        break;
      }
      bpos_ = pos_;
      blen_ = r;
    }
    return done;
  }
  offile_off_t skip(offile_off_t n) override
  {
    if (!status_.good() || n <= 0) return 0;
    offile_off_t k = size_ - pos_ < n ? size_ - pos_ : n;
    pos_ += k;
    return k;
  }
  void putback(offile_off_t n) override
  {
    if (n > 0) pos_ = n > pos_ ? 0 : pos_ - n;
  }
  int fd() const { return fd_; }
  offile_off_t size() const { return size_; }

private:
  static constexpr offile_off_t kBuf = 32768; /* the header of most files in one read */
  void take_buffer()
  {
    read_buffer &tb = tl_read_buffer;
    if (!tb.busy) { /* the usual case: one stream per thread at a time */
      if (!tb.p) tb.p = new unsigned char[kBuf];
      tb.busy = true;
      buf_ = tb.p;
    } else {
      buf_ = new unsigned char[kBuf];
      own_buf_ = true;
    }
  }
  int fd_;
  bool owns_;
  bool own_buf_ = false;
  OFCondition status_ = EC_Normal;
  offile_off_t size_ = 0, pos_ = 0, bpos_ = 0, blen_ = 0;
  unsigned char *buf_ = nullptr;
};

class FdStream : public DcmInputStream {
public:
  /* owns: fd is closed with the stream. fd < 0 gives a stream in error. */
  FdStream(int fd, const std::string &path, bool owns) : DcmInputStream(&producer_), producer_(fd, owns), path_(path) {}
  DcmInputStreamFactory *newFactory() const override;
  int fd() const { return producer_.fd(); }
  offile_off_t size() const { return producer_.size(); }

private:
  FdProducer producer_;
  std::string path_;
};

/* Reopens the file at a value's offset: how a value left on disk is loaded later. */
class FdStreamFactory : public DcmInputStreamFactory {
public:
  FdStreamFactory(const std::string &path, offile_off_t off) : path_(path), off_(off) {}
  DcmInputStream *create() const override
  {
    FdStream *s = new FdStream(open(path_.c_str(), O_RDONLY | O_CLOEXEC), path_, true);
    s->skip(off_); /* short when the file shrank since: the load then fails (end of stream) */
    return s;
  }
  DcmInputStreamFactory *clone() const override { return new FdStreamFactory(*this); }
  DcmInputStreamFactoryType ident() const override { return DFT_DcmInputFileStreamFactory; }

private:
  std::string path_;
  offile_off_t off_;
};

DcmInputStreamFactory *FdStream::newFactory() const
{
  /* as DCMTK's file stream: no factory once a compression filter (deflate) sits in between,
   * whose offsets are not the file's */
  if (currentProducer() != &producer_) return nullptr;
  return new FdStreamFactory(path_, tell());
}

/* What DcmFileFormat::loadFile does, on an FdStream: meta header and dataset, up to stop. */
OFCondition parse(DcmFileFormat &ff, FdStream &st, const DcmTagKey &stop)
{
  ff.clear();
  ff.setReadMode(ERM_autoDetect);
  ff.transferInit();
  OFCondition c = ff.readUntilTag(st, EXS_Unknown, EGL_noChange, DCM_MaxReadLength, stop);
  ff.transferEnd();
  return c;
}

/* ---- classic images: the header up to group 0029, the Pixel Data found at the end ----
 * Everything read_attributes needs of a classic single-frame image lies in groups 0002-0028;
 * what follows (vendor groups: GE's 0043 holds 70 elements, a fifth of its header) is parsed
 * only to reach the Pixel Data. So a file is first parsed up to (0029,0000). When it is a
 * classic single-frame CT, MR, PET or Secondary Capture image in a native little-endian
 * syntax, not a mosaic, its Pixel Data is where such a file keeps it: the last element, a
 * 7FE0,0010 header (explicit VR: OB/OW, 4-byte length) whose length is exactly Rows x Columns x
 * BitsAllocated/8 (padded to even), ending at the end of the file, and not inside the part
 * already parsed. All of that is checked on the file's bytes; the samples are then read from
 * there when decoded. Any other file (multi-frame, mosaic, enhanced, encapsulated, big-endian,
 * Pixel Data not last, a truncated file, a parse error in the first part) is parsed whole, as
 * before, so every refusal and message stays the full parser's. */
const DcmTagKey kHeaderStop(0x0029, 0x0000);
/* A Philips file is parsed on, past its ScaleSlope (2005,100E): philips_scale. */
const DcmTagKey kPhilipsStop(0x2005, 0x100F);

bool philips(DcmDataset *ds)
{
  const char *m = nullptr;
  return ds->findAndGetString(DCM_Manufacturer, m).good() && m && !strncasecmp(m, "philips", 7);
}

bool classic_image(DcmDataset *ds)
{
  const char *sop = nullptr;
  if (ds->findAndGetString(DCM_SOPClassUID, sop).bad() || !sop) return false;
  return !strcmp(sop, UID_CTImageStorage) || !strcmp(sop, UID_MRImageStorage) ||
         !strcmp(sop, UID_PositronEmissionTomographyImageStorage) || !strcmp(sop, UID_SecondaryCaptureImageStorage);
}

/* The fast case's Pixel Data: *off (value offset in the file), *len (bytes of samples). */
bool locate_pixels(DcmDataset *ds, const FdStream &st, offile_off_t *off, size_t *len)
{
  const E_TransferSyntax x = ds->getOriginalXfer();
  if (x != EXS_LittleEndianExplicit && x != EXS_LittleEndianImplicit) return false;
  if (!classic_image(ds) || ds->tagExists(DCM_NumberOfFrames)) return false;
  OFString itype;
  if (ds->findAndGetOFStringArray(DCM_ImageType, itype).good() && itype.find("MOSAIC") != OFString_npos) return false;
  Uint16 rows = 0, cols = 0, ba = 0;
  if (ds->findAndGetUint16(DCM_Rows, rows).bad() || ds->findAndGetUint16(DCM_Columns, cols).bad() ||
      ds->findAndGetUint16(DCM_BitsAllocated, ba).bad() || !rows || !cols || (ba != 8 && ba != 16 && ba != 32))
    return false;
  const uint64_t n = (uint64_t)rows * cols * (ba / 8), padded = n + (n & 1);
  const bool explicit_vr = x == EXS_LittleEndianExplicit;
  const offile_off_t hdr = explicit_vr ? 12 : 8, size = st.size();
  if ((uint64_t)size < padded + (uint64_t)hdr) return false;
  const offile_off_t at = size - (offile_off_t)padded - hdr;
  if (at + hdr < st.tell()) return false; /* inside what the parser read: not the last element */
  unsigned char b[12];
  if (pread(st.fd(), b, (size_t)hdr, at) != (ssize_t)hdr) return false;
  if (b[0] != 0xE0 || b[1] != 0x7F || b[2] != 0x10 || b[3] != 0x00) return false;
  uint32_t l;
  if (explicit_vr) {
    if (!((b[4] == 'O' && (b[5] == 'W' || b[5] == 'B')) && b[6] == 0 && b[7] == 0)) return false;
    memcpy(&l, b + 8, 4);
  } else
    memcpy(&l, b + 4, 4);
  if (l != padded) return false;
  *off = at + hdr;
  *len = (size_t)n;
  return true;
}

int finish(DcmFileFormat &ff, OFCondition c, int flags, bool located, struct dcm_file *out, char *err, size_t errlen)
{
  DcmDataset *ds = ff.getDataset();
  if (c.bad()) {
    /* A file that parsed as far as its image attributes and then ended is a truncated DICOM
     * file, not "not DICOM": say so, so that a damaged transfer is not mistaken for junk. */
    bool image = ds && (ds->tagExists(DCM_Rows) || ds->tagExists(DCM_PixelData));
    if ((c == EC_StreamNotifyClient || c == EC_InvalidStream) && image)
      return tp_fail(err, errlen, TP_EPIXEL, "file truncated: premature end inside the dataset (%s)", c.text());
    DcmMetaInfo *mi = ff.getMetaInfo();
    if (mi && mi->card() > 0)
      return tp_fail(err, errlen, TP_ENOTDICOM, "truncated or corrupt DICOM file: its meta header parses, its dataset does not (%s)", c.text());
    if (c == EC_InvalidStream || c == EC_FileMetaInfoHeaderMissing || c == EC_UnknownVR)
      return tp_fail(err, errlen, TP_ENOTDICOM, "not a DICOM file (%s)", c.text());
    return tp_fail(err, errlen, TP_ENOTDICOM, "cannot parse as DICOM: %s", c.text());
  }
  if (!ds || ds->card() == 0) return tp_fail(err, errlen, TP_ENOTDICOM, "not a DICOM file (empty dataset)");
  DcmXfer xf(ds->getOriginalXfer());
  if (xf.getXfer() == EXS_Unknown) return tp_fail(err, errlen, TP_ETSYNTAX, "unknown transfer syntax");
  OFString meta_ts;
  DcmMetaInfo *mi = ff.getMetaInfo();
  if (mi && mi->findAndGetOFString(DCM_TransferSyntaxUID, meta_ts).good() && !meta_ts.empty() &&
      DcmXfer(meta_ts.c_str()).getXfer() == EXS_Unknown)
    return tp_fail(err, errlen, TP_ETSYNTAX, "transfer syntax %s is not one this reader knows", meta_ts.c_str());
  prune(ds, keep);
  int rc = read_attributes(ds, out, located, err, errlen);
  if (rc || located) return rc; /* located: its length was checked against Rows x Columns x BitsAllocated */
  prune(ds, keep_pixel);
  return read_pixels(ds, out, flags & DCM_READ_PIXELS, err, errlen);
}

} // namespace

struct dcm_handle {
  DcmFileFormat ff;  /* what is left of the file after dcm_open: the attributes read, Pixel Data (lazy) */
  std::string path;
  offile_off_t pix_off = -1; /* >= 0: native samples at this file offset (locate_pixels), not in ff */
  size_t pix_len = 0;
};

namespace {
int with_path(int rc, const std::string &path, char *err, size_t errlen)
{
  if (rc && err && errlen) {
    std::string why = err;
    tp_fail(err, errlen, rc, "%s: %s", path.c_str(), why.c_str());
  }
  return rc;
}
} // namespace

extern "C" int dcm_open(const char *path, struct dcm_file *out, struct dcm_handle **hp, char *err, size_t errlen)
{
  memset(out, 0, sizeof *out);
  *hp = nullptr;
  dcm_handle *h = nullptr;
  try {
    init_codecs();
    int fd = open(path, O_RDONLY | O_CLOEXEC);
    if (fd < 0)
      return tp_fail(err, errlen, errno == ENOENT ? TP_ENOENT : TP_EIO, "%s: %s", path, strerror(errno));
    h = new dcm_handle;
    h->path = path;
    /* From the file, not from memory: a file stream refuses an element longer than the rest of
     * the file, where DCMTK's buffer stream would first allocate the declared length (the
     * fuzzer found a 4 GB value in a 25 kB file that way). What DcmFileFormat::loadFile does,
     * on FdStream instead of DCMTK's stdio stream. */
    OFCondition c;
    bool located = false;
    {
      FdStream st(fd, h->path, false);
      if (st.status().good()) {
        c = parse(h->ff, st, kHeaderStop);
        if (c.good() && philips(h->ff.getDataset())) {
          /* its ScaleSlope (philips_scale) lies in group 2005: parsed again, that far */
          FdStream st2(fd, h->path, false);
          c = st2.status().good() ? parse(h->ff, st2, kPhilipsStop) : st2.status();
          located = c.good() && locate_pixels(h->ff.getDataset(), st2, &h->pix_off, &h->pix_len);
        } else
          located = c.good() && locate_pixels(h->ff.getDataset(), st, &h->pix_off, &h->pix_len);
      }
    }
    if (!located) { /* the whole file (also: the first part did not parse; the full parse says why) */
      h->pix_off = -1;
      FdStream st(fd, h->path, false);
      c = st.status();
      if (c.bad()) {
        close(fd);
        delete h;
        return tp_fail(err, errlen, TP_EIO, "%s: not a regular file", path);
      }
      c = parse(h->ff, st, DCM_UndefinedTagKey);
    }
    close(fd);
    int rc = finish(h->ff, c, DCM_READ_HEADER, located, out, err, errlen);
    if (rc) {
      delete h;
      dcm_file_free(out);
      return with_path(rc, path, err, errlen);
    }
    /* the handle of every file of a series is kept until its pixels are decoded: keep only what
     * decoding needs. Located samples need nothing of the dataset; otherwise the meta header
     * has been checked and the dataset knows its transfer syntax. */
    if (located) h->ff.clear();
    else if (DcmMetaInfo *mi = h->ff.getMetaInfo()) mi->clear();
    *hp = h;
    return 0;
  } catch (const std::bad_alloc &) {
    delete h;
    return tp_fail(err, errlen, TP_ENOMEM, "%s: out of memory", path);
  } catch (...) {
    delete h;
    return tp_fail(err, errlen, TP_EINTERNAL, "%s: unexpected exception in DICOM reader", path);
  }
}

namespace {
/* The samples locate_pixels found, read straight from the file. */
int read_located(const dcm_handle *h, struct dcm_file *f, char *err, size_t errlen)
{
  if (native_bytes(f) != h->pix_len) return tp_fail(err, errlen, TP_EINTERNAL, "image attributes changed since dcm_open");
  int fd = open(h->path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return tp_fail(err, errlen, errno == ENOENT ? TP_ENOENT : TP_EIO, "%s", strerror(errno));
  /* the file's samples, in a buffer this thread keeps for the next plane: a fresh one per plane
   * (with the plane's own int32 buffer beside it) made malloc return and re-fault the top of the
   * heap every time (MR brain: +380 page faults). Not zeroed: every byte is read. */
  thread_local std::unique_ptr<unsigned char[]> raw;
  thread_local size_t raw_cap = 0;
  if (raw_cap < h->pix_len) {
    raw.reset(new unsigned char[h->pix_len]);
    raw_cap = h->pix_len;
  }
  size_t got = 0;
  while (got < h->pix_len) {
    ssize_t r = pread(fd, raw.get() + got, h->pix_len - got, h->pix_off + (offile_off_t)got);
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0) break;
    got += (size_t)r;
  }
  close(fd);
  if (got < h->pix_len)
    return tp_fail(err, errlen, TP_EPIXEL, "file truncated since it was read: Pixel Data holds %zu of %zu bytes", got, h->pix_len);
  return native_from_raw(raw.get(), f, err, errlen);
}
} // namespace

extern "C" int dcm_decode(struct dcm_handle *h, struct dcm_file *f, char *err, size_t errlen)
{
  try {
    free(f->pixels);
    f->pixels = nullptr;
    int rc = h->pix_off >= 0 ? read_located(h, f, err, errlen) : read_pixels(h->ff.getDataset(), f, 1, err, errlen);
    if (rc) {
      free(f->pixels); /* no half-decoded frames after an error */
      f->pixels = nullptr;
    }
    return with_path(rc, h->path, err, errlen);
  } catch (const std::bad_alloc &) {
    return tp_fail(err, errlen, TP_ENOMEM, "%s: out of memory", h->path.c_str());
  } catch (...) {
    return tp_fail(err, errlen, TP_EINTERNAL, "%s: unexpected exception in DICOM reader", h->path.c_str());
  }
}

extern "C" void dcm_close(struct dcm_handle *h) { delete h; }

extern "C" void dcm_set_j2k_threads(int n) { g_j2k_threads = n < 1 ? 1 : n > 64 ? 64 : n; }

extern "C" int dcm_read_file(const char *path, int flags, struct dcm_file *out, char *err, size_t errlen)
{
  struct dcm_handle *h;
  int rc = dcm_open(path, out, &h, err, errlen);
  if (!rc && (flags & DCM_READ_PIXELS)) rc = dcm_decode(h, out, err, errlen);
  dcm_close(h);
  return rc;
}

extern "C" int dcm_read_mem(const void *buf, size_t len, int flags, struct dcm_file *out, char *err, size_t errlen)
{
  /* Through an anonymous in-memory file, so that bytes from memory take exactly the path of a
   * file on disk (DCMTK checks element lengths against the file size there, lazy loading). */
  memset(out, 0, sizeof *out);
  int fd = memfd_create("tp-dcm", MFD_CLOEXEC);
  if (fd < 0) return tp_fail(err, errlen, TP_EIO, "memfd_create: %s", strerror(errno));
  const uint8_t *p = (const uint8_t *)buf;
  for (size_t off = 0; off < len;) {
    ssize_t w = write(fd, p + off, len - off);
    if (w <= 0) {
      close(fd);
      return tp_fail(err, errlen, TP_EIO, "memfd write: %s", strerror(errno));
    }
    off += (size_t)w;
  }
  char path[64];
  snprintf(path, sizeof path, "/proc/self/fd/%d", fd);
  char why[512] = "";
  int rc = dcm_read_file(path, flags, out, why, sizeof why);
  close(fd);
  if (rc) {
    /* drop the /proc path dcm_read_file put in front */
    const char *w = strncmp(why, path, strlen(path)) == 0 && why[strlen(path)] == ':' ? why + strlen(path) + 2 : why;
    tp_fail(err, errlen, rc, "%s", w);
  }
  return rc;
}

extern "C" void dcm_file_free(struct dcm_file *f)
{
  if (!f) return;
  free(f->pixels);
  free(f->frame_ipp);
  free(f->frame_slope);
  free(f->frame_intercept);
  f->pixels = nullptr;
  f->frame_ipp = nullptr;
  f->frame_slope = f->frame_intercept = nullptr;
}
