function file = lpvsid_write_model(model, dir)
%LPVSID_WRITE_MODEL MODEL (a struct as lpvsid_identify returns it, or any
%   struct with the PBSID toolbox's A = [A1 ... Am], B, C, D, K and m) as a
%   MAT-file in DIR that the binary's --model reads.
if ~isstruct(model) || ~isscalar(model)
  error('lpvsid:model', 'lpvsid: the model must be a struct with A = [A1 ... Am], B, C, D, K (as lpvsid_identify returns it)');
end
need = {'A', 'B', 'C', 'D', 'K'};
for i = 1:numel(need)
  if ~isfield(model, need{i})
    error('lpvsid:model', 'lpvsid: the model struct has no field %s', need{i});
  end
end
s = struct();
keep = {'A', 'B', 'C', 'D', 'K', 'm', 'r', 'Ts', 'u0', 'y0'};
for i = 1:numel(keep)
  if isfield(model, keep{i})
    s.(keep{i}) = double(model.(keep{i}));
  end
end
if isfield(model, 'provenance_json') && ischar(model.provenance_json)
  s.provenance = model.provenance_json;
end
file = fullfile(dir, 'model.mat');
save('-v7', file, '-struct', 's');
end
