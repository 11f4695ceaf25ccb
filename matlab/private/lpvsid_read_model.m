function model = lpvsid_read_model(file)
%LPVSID_READ_MODEL The model struct of a MAT-file that `lpvsid export --to
%   mat` wrote: A = [A1 ... Am], B, C, D, K, m, r, Ts, u0, y0, info, and
%   the provenance decoded from its JSON text (kept in provenance_json,
%   which goes back to the binary unchanged).
s = load(file);
model = struct('A', s.A, 'B', s.B, 'C', s.C, 'D', s.D, 'K', s.K, 'm', s.m, 'r', s.r, 'Ts', s.Ts, ...
  'u0', s.u0, 'y0', s.y0, 'info', s.info);
if isfield(s, 'provenance')
  model.provenance_json = s.provenance;
  record = jsondecode(s.provenance);
  model.provenance = record.method;
  model.singular_values = record.singular_values(:)';
end
end
